// yarp_image_receiver: the receiving half of a baseline YARP-to-YARP image latency
// measurement for `iolite bench yarp`.
//
// Opens an input port for yarp::sig::ImageOf<PixelRgb>, optionally connects it from a
// source port (tcp), reads --count images with blocking reads and, for each, takes
// SystemClock::nowSystem() right after the read returns and subtracts the envelope
// time (yarp::os::Stamp, written by the sender right before its write). The first
// --warmup frames are skipped. stdout gets exactly one line, a JSON object:
//   {"count":N,"p50_us":..,"p90_us":..,"p99_us":..,"max_us":..,"width":W,"height":H}
// (nearest-rank quantiles of the one-way latency in microseconds). Everything else,
// YARP's own log lines included, goes to stderr. Builds unchanged against YARP 3.12 and YARP 4.0.
//
// Usage: yarp_image_receiver [--name /bench/img:i] [--from /bench/img:o] [--count 300]
//          [--warmup 10] [--timeout 60] [--width W --height H]
// Exit codes: 0 ok, 1 usage / port / name-server / connect error, 3 timed out (the
// JSON line then holds what was measured so far).

#include <yarp/os/BufferedPort.h>
#include <yarp/os/Network.h>
#include <yarp/os/Stamp.h>
#include <yarp/os/SystemClock.h>
#include <yarp/sig/Image.h>

#include "yarp_bench_common.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstdio>
#include <cstdlib>
#include <mutex>
#include <string>
#include <thread>
#include <unistd.h>
#include <vector>

namespace {

struct Options {
    std::string name = "/bench/img:i";
    std::string from;
    int count = 300;
    int warmup = 10;
    double timeout = 60.0;
    int width = 0;   // 0: not checked
    int height = 0;  // 0: not checked
};

void usage(const char* prog) {
    std::fprintf(stderr,
                 "usage: %s [--name PORT] [--from SOURCE_PORT] [--count N] [--warmup W]\n"
                 "          [--timeout SECONDS] [--width W] [--height H]\n"
                 "defaults: --name /bench/img:i --count 300 --warmup 10 --timeout 60\n"
                 "--count includes the warm-up frames; --width/--height enable a size check\n",
                 prog);
}

// Returns false (after printing why) on a bad command line.
bool parse_args(int argc, char** argv, Options& o) {
    using yarp_bench::checked;
    using yarp_bench::parse_double;
    using yarp_bench::parse_int;
    return yarp_bench::parse_options(argc, argv, usage, [&](const std::string& key, const char* val) {
        if (key == "--name") { o.name = val; return yarp_bench::Option::Set; }
        if (key == "--from") { o.from = val; return yarp_bench::Option::Set; }
        if (key == "--count") return checked(parse_int(val, o.count) && o.count > 0);
        if (key == "--warmup") return checked(parse_int(val, o.warmup) && o.warmup >= 0);
        if (key == "--timeout") return checked(parse_double(val, o.timeout) && o.timeout > 0.0);
        if (key == "--width") return checked(parse_int(val, o.width) && o.width > 0);
        if (key == "--height") return checked(parse_int(val, o.height) && o.height > 0);
        return yarp_bench::Option::Unknown;
    });
}

// Nearest rank: the smallest sample with at least p percent of the samples <= it.
double nearest_rank(const std::vector<double>& sorted, double p) {
    if (sorted.empty()) return 0.0;
    const double n = static_cast<double>(sorted.size());
    long rank = static_cast<long>(std::ceil(p / 100.0 * n));
    rank = std::max(1L, std::min(rank, static_cast<long>(sorted.size())));
    return sorted[static_cast<size_t>(rank - 1)];
}

// Writes the result line to `out` (the original stdout, see main).
void print_json(FILE* out, std::vector<double> samples, int width, int height) {
    std::sort(samples.begin(), samples.end());
    const double max = samples.empty() ? 0.0 : samples.back();
    std::fprintf(out,
        "{\"count\":%zu,\"p50_us\":%.1f,\"p90_us\":%.1f,\"p99_us\":%.1f,\"max_us\":%.1f,"
        "\"width\":%d,\"height\":%d}\n",
        samples.size(), nearest_rank(samples, 50.0), nearest_rank(samples, 90.0),
        nearest_rank(samples, 99.0), max, width, height);
    std::fflush(out);
}

}  // namespace

int main(int argc, char** argv) {
    Options opt;
    if (!parse_args(argc, argv, opt)) {
        usage(argv[0]);
        return 1;
    }
    // YARP logs [INFO] lines to stdout. Keep stdout for the JSON line alone: save the
    // real stdout and point file descriptor 1 at stderr for everything else.
    std::fflush(stdout);
    const int json_fd = dup(STDOUT_FILENO);
    FILE* json_out = json_fd >= 0 ? fdopen(json_fd, "w") : nullptr;
    if (json_out == nullptr || dup2(STDERR_FILENO, STDOUT_FILENO) < 0) {
        std::perror("error: cannot redirect stdout");
        return 1;
    }
    const bool check_size = opt.width > 0 || opt.height > 0;
    const double t_start = yarp::os::SystemClock::nowSystem();

    yarp::os::Network yarp;
    if (!yarp_bench::name_server_reachable()) return 1;

    yarp::os::BufferedPort<yarp::sig::ImageOf<yarp::sig::PixelRgb>> port;
    // FIFO instead of "keep only the newest": every frame is read, none is dropped.
    port.setStrict(true);
    if (!port.open(opt.name)) {
        std::fprintf(stderr, "error: cannot open port %s\n", opt.name.c_str());
        return 1;
    }

    if (!opt.from.empty()) {
        const double deadline = yarp::os::SystemClock::nowSystem() + 10.0;
        bool connected = false;
        while (!connected) {
            connected = yarp::os::Network::connect(opt.from, opt.name, "tcp", true);
            if (connected) break;
            if (yarp::os::SystemClock::nowSystem() >= deadline) break;
            yarp::os::SystemClock::delaySystem(0.1);
        }
        if (!connected) {
            std::fprintf(stderr, "error: cannot connect %s to %s (tcp) within 10 s\n",
                         opt.from.c_str(), opt.name.c_str());
            port.close();
            return 1;
        }
        std::fprintf(stderr, "connected %s -> %s (tcp)\n", opt.from.c_str(), opt.name.c_str());
    }

    // Watchdog: after --timeout seconds (counted from start-up) unblock read().
    std::mutex mtx;
    std::condition_variable cv;
    bool finished = false;
    std::atomic<bool> timed_out{false};
    const double remaining = opt.timeout - (yarp::os::SystemClock::nowSystem() - t_start);
    std::thread watchdog([&]() {
        std::unique_lock<std::mutex> lock(mtx);
        const auto wait = std::chrono::duration<double>(std::max(0.0, remaining));
        if (!cv.wait_for(lock, wait, [&]() { return finished; })) {
            timed_out = true;
            port.interrupt();
        }
    });

    std::vector<double> samples;
    samples.reserve(static_cast<size_t>(std::max(0, opt.count - opt.warmup)));
    int received = 0;
    int size_mismatches = 0;
    int seq_gaps = 0;
    int last_seq = -1;
    int last_w = 0;
    int last_h = 0;
    while (received < opt.count) {
        yarp::sig::ImageOf<yarp::sig::PixelRgb>* img = port.read(true);
        const double now = yarp::os::SystemClock::nowSystem();
        if (img == nullptr) break;  // interrupted (timeout) or port closed

        yarp::os::Stamp stamp;
        const bool has_stamp = port.getEnvelope(stamp) && stamp.isValid();
        last_w = static_cast<int>(img->width());
        last_h = static_cast<int>(img->height());
        ++received;

        if (check_size && ((opt.width > 0 && last_w != opt.width) ||
                           (opt.height > 0 && last_h != opt.height))) {
            ++size_mismatches;
            if (size_mismatches <= 5) {
                std::fprintf(stderr, "warning: image %d is %dx%d, expected %dx%d\n",
                             received - 1, last_w, last_h, opt.width, opt.height);
            }
        }
        if (!has_stamp) {
            std::fprintf(stderr, "warning: image %d has no envelope, not measured\n",
                         received - 1);
            continue;
        }
        if (last_seq >= 0 && stamp.getCount() != last_seq + 1) ++seq_gaps;
        last_seq = stamp.getCount();

        if (received > opt.warmup) {
            samples.push_back((now - stamp.getTime()) * 1e6);
        }
    }

    {
        std::lock_guard<std::mutex> lock(mtx);
        finished = true;
    }
    cv.notify_all();
    watchdog.join();

    if (size_mismatches > 0) {
        std::fprintf(stderr, "warning: %d image(s) had an unexpected size\n", size_mismatches);
    }
    if (seq_gaps > 0) {
        std::fprintf(stderr, "warning: %d gap(s) in the envelope sequence numbers\n", seq_gaps);
    }
    const bool short_read = received < opt.count;
    if (short_read) {
        if (timed_out) {
            std::fprintf(stderr, "error: timed out after %.1f s: %d of %d images received\n",
                         opt.timeout, received, opt.count);
        } else {
            std::fprintf(stderr, "error: input closed: %d of %d images received\n", received,
                         opt.count);
        }
    }
    port.close();
    print_json(json_out, samples, last_w, last_h);
    std::fclose(json_out);
    return short_read ? 3 : 0;
}
