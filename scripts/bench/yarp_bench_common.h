// What yarp_image_sender and yarp_image_receiver share: parsing `--key value` command
// lines and checking that a YARP name server answers. Header-only, YARP 3.12 and 4.0.

#pragma once

#include <yarp/os/Network.h>

#include <cstdio>
#include <cstdlib>
#include <string>

namespace yarp_bench {

/// What an option setter says about one `--key value` pair.
enum class Option { Set, BadValue, Unknown };

inline bool parse_int(const char* s, int& out) {
    char* end = nullptr;
    long v = std::strtol(s, &end, 10);
    if (end == s || *end != '\0') return false;
    out = static_cast<int>(v);
    return true;
}

inline bool parse_double(const char* s, double& out) {
    char* end = nullptr;
    double v = std::strtod(s, &end);
    if (end == s || *end != '\0') return false;
    out = v;
    return true;
}

/// Walks `--key value` pairs, handing each to `set(key, value)`; `--help` prints `usage`
/// and exits 0. Returns false (after printing why) on a bad command line.
template <class Set>
bool parse_options(int argc, char** argv, void (*usage)(const char*), Set&& set) {
    for (int i = 1; i < argc; ++i) {
        std::string key = argv[i];
        if (key == "--help" || key == "-h") {
            usage(argv[0]);
            std::exit(0);
        }
        if (i + 1 >= argc) {
            std::fprintf(stderr, "error: option %s needs a value\n", key.c_str());
            return false;
        }
        const char* val = argv[++i];
        switch (set(key, val)) {
        case Option::Set:
            break;
        case Option::BadValue:
            std::fprintf(stderr, "error: bad value '%s' for %s\n", val, key.c_str());
            return false;
        case Option::Unknown:
            std::fprintf(stderr, "error: unknown option %s\n", key.c_str());
            return false;
        }
    }
    return true;
}

/// `Set` when `ok`, else `BadValue`.
inline Option checked(bool ok) { return ok ? Option::Set : Option::BadValue; }

/// True when a name server answers; says what to check otherwise.
inline bool name_server_reachable() {
    if (yarp::os::Network::checkNetwork(5.0)) return true;
    std::fprintf(stderr,
                 "error: no YARP name server reachable (start one with `yarpserver`, "
                 "check YARP_CONFIG_HOME/yarp.conf and YARP_IP)\n");
    return false;
}

}  // namespace yarp_bench
