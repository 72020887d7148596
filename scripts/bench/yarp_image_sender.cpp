// yarp_image_sender: the sending half of a baseline YARP-to-YARP image latency
// measurement for `iolite bench yarp`.
//
// Opens an output port carrying yarp::sig::ImageOf<PixelRgb>, waits for readers,
// then sends --count images at --rate Hz. Every image carries an envelope
// yarp::os::Stamp(seq, SystemClock::nowSystem()) taken right before the write, so a
// reader in any process or language can compute one-way latency as
// (its receive wall-clock time) - (envelope time). Writes are strict: no frame is
// dropped. Builds unchanged against YARP 3.12 and YARP 4.0.
//
// Usage: yarp_image_sender [--name /bench/img:o] [--width 640] [--height 480]
//          [--count 300] [--rate 30] [--wait-for 1] [--wait-timeout 20]
// All output (YARP's [INFO] log lines included) goes to stderr.
// Exit codes: 0 ok, 1 usage / port / name-server error, 2 readers not connected in time.

#include <yarp/os/BufferedPort.h>
#include <yarp/os/Network.h>
#include <yarp/os/Stamp.h>
#include <yarp/os/SystemClock.h>
#include <yarp/sig/Image.h>

#include "yarp_bench_common.h"

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <unistd.h>

namespace {

struct Options {
    std::string name = "/bench/img:o";
    int width = 640;
    int height = 480;
    int count = 300;
    double rate = 30.0;
    int wait_for = 1;
    double wait_timeout = 20.0;
};

void usage(const char* prog) {
    std::fprintf(stderr,
                 "usage: %s [--name PORT] [--width W] [--height H] [--count N] [--rate HZ]\n"
                 "          [--wait-for CONNECTIONS] [--wait-timeout SECONDS]\n"
                 "defaults: --name /bench/img:o --width 640 --height 480 --count 300 --rate 30\n"
                 "          --wait-for 1 --wait-timeout 20 (--wait-for 0: do not wait)\n",
                 prog);
}

// Returns false (after printing why) on a bad command line.
bool parse_args(int argc, char** argv, Options& o) {
    using yarp_bench::checked;
    using yarp_bench::parse_double;
    using yarp_bench::parse_int;
    return yarp_bench::parse_options(argc, argv, usage, [&](const std::string& key, const char* val) {
        if (key == "--name") { o.name = val; return yarp_bench::Option::Set; }
        if (key == "--width") return checked(parse_int(val, o.width) && o.width > 0);
        if (key == "--height") return checked(parse_int(val, o.height) && o.height > 0);
        if (key == "--count") return checked(parse_int(val, o.count) && o.count >= 0);
        if (key == "--rate") return checked(parse_double(val, o.rate) && o.rate > 0.0);
        if (key == "--wait-for") return checked(parse_int(val, o.wait_for) && o.wait_for >= 0);
        if (key == "--wait-timeout") {
            return checked(parse_double(val, o.wait_timeout) && o.wait_timeout >= 0.0);
        }
        return yarp_bench::Option::Unknown;
    });
}

// A pattern that changes with every frame, so no two consecutive images are equal.
void fill_pattern(yarp::sig::ImageOf<yarp::sig::PixelRgb>& img, int seq) {
    const size_t w = img.width();
    const size_t h = img.height();
    const unsigned s = static_cast<unsigned>(seq);
    for (size_t y = 0; y < h; ++y) {
        auto* row = reinterpret_cast<yarp::sig::PixelRgb*>(img.getRow(y));
        for (size_t x = 0; x < w; ++x) {
            row[x].r = static_cast<unsigned char>(x + s);
            row[x].g = static_cast<unsigned char>(y + 3 * s);
            row[x].b = static_cast<unsigned char>((x ^ y) + 7 * s);
        }
    }
}

}  // namespace

int main(int argc, char** argv) {
    Options opt;
    if (!parse_args(argc, argv, opt)) {
        usage(argv[0]);
        return 1;
    }
    // YARP logs [INFO] lines to stdout; send them to stderr with everything else.
    std::fflush(stdout);
    dup2(STDERR_FILENO, STDOUT_FILENO);

    yarp::os::Network yarp;
    if (!yarp_bench::name_server_reachable()) return 1;

    yarp::os::BufferedPort<yarp::sig::ImageOf<yarp::sig::PixelRgb>> port;
    if (!port.open(opt.name)) {
        std::fprintf(stderr, "error: cannot open port %s\n", opt.name.c_str());
        return 1;
    }

    if (opt.wait_for > 0) {
        const double deadline = yarp::os::SystemClock::nowSystem() + opt.wait_timeout;
        while (port.getOutputCount() < opt.wait_for) {
            if (yarp::os::SystemClock::nowSystem() >= deadline) {
                std::fprintf(stderr,
                             "error: %s has %d connection(s), wanted %d within %.1f s\n",
                             opt.name.c_str(), port.getOutputCount(), opt.wait_for,
                             opt.wait_timeout);
                port.close();
                return 2;
            }
            yarp::os::SystemClock::delaySystem(0.01);
        }
        // Let the new connection settle before the first frame.
        yarp::os::SystemClock::delaySystem(0.2);
    }

    std::fprintf(stderr, "sending %d images %dx%d at %.1f Hz on %s (%d connection(s))\n",
                 opt.count, opt.width, opt.height, opt.rate, opt.name.c_str(),
                 port.getOutputCount());

    const double period = 1.0 / opt.rate;
    const double start = yarp::os::SystemClock::nowSystem();
    for (int seq = 0; seq < opt.count; ++seq) {
        // Absolute schedule, so slow iterations do not accumulate drift.
        const double due = start + seq * period;
        const double wait = due - yarp::os::SystemClock::nowSystem();
        if (wait > 0.0) yarp::os::SystemClock::delaySystem(wait);

        // The previous frame must be fully sent before the envelope is replaced,
        // else it could leave with this frame's stamp.
        port.waitForWrite();
        yarp::sig::ImageOf<yarp::sig::PixelRgb>& img = port.prepare();
        img.resize(opt.width, opt.height);
        fill_pattern(img, seq);

        yarp::os::Stamp stamp(seq, yarp::os::SystemClock::nowSystem());
        port.setEnvelope(stamp);
        port.writeStrict();
    }
    port.waitForWrite();

    yarp::os::SystemClock::delaySystem(0.5);
    port.close();
    std::fprintf(stderr, "sent %d images in %.2f s\n", opt.count,
                 yarp::os::SystemClock::nowSystem() - start);
    return 0;
}
