// A robot node around fastslow's C API: a fixed-rate control loop that reads place matches and
// the bias controller's state while doing its own work, a map built on the first traversal and
// saved to a file, the map reused from that file on the next start, and a clean shutdown on
// SIGINT (Ctrl-C) or SIGTERM.
//
//   robot_node --emulated --map corridor.fsdb --seconds 20   # 1st start: builds and saves the map
//   robot_node --emulated --map corridor.fsdb --seconds 20   # 2nd start: loads it, matches live
//   robot_node --camera [SERIAL] --map lab.fsdb              # a DAVIS346 on USB
//
// With --emulated the built-in simulator drives down a corridor behind the emulated DAVIS346
// (traversal 1 builds the map, traversal 2 of the same corridor queries it).

#include "fastslow.h"

#include <atomic>
#include <chrono>
#include <csignal>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <string>
#include <thread>

namespace {

std::atomic<bool> g_stop{false};
static_assert(std::atomic<bool>::is_always_lock_free, "the signal handler needs a lock-free flag");

extern "C" void on_signal(int) { g_stop.store(true, std::memory_order_relaxed); }

struct Options {
    std::string map = "fastslow-map.fsdb";
    bool emulated = false;
    std::string serial;               // empty: the first DAVIS346 found
    double seconds = 0.0;             // camera seconds to run; 0: until SIGINT
    double loop_hz = 50.0;            // the node's control-loop rate
    double route_m = 30.0;            // emulated corridor length
    std::string controller = "fast-slow";
    bool unpinned = false;
};

[[noreturn]] void usage(const char* why) {
    std::fprintf(stderr,
                 "robot_node: %s\n"
                 "usage: robot_node (--emulated | --camera [SERIAL]) [--map FILE] [--seconds S]\n"
                 "                  [--loop-hz HZ] [--route-m M] [--controller NAME] [--unpinned]\n",
                 why);
    std::exit(2);
}

double number(const char* flag, const char* text) {
    char* end = nullptr;
    double v = std::strtod(text, &end);
    if (end == text || *end != '\0' || !(v >= 0.0)) {
        std::fprintf(stderr, "robot_node: %s wants a non-negative number, got \"%s\"\n", flag, text);
        std::exit(2);
    }
    return v;
}

Options parse(int argc, char** argv) {
    Options o;
    bool source = false;
    for (int i = 1; i < argc; ++i) {
        std::string a = argv[i];
        auto value = [&](const char* flag) -> const char* {
            if (i + 1 >= argc) usage((std::string(flag) + " needs a value").c_str());
            return argv[++i];
        };
        if (a == "--emulated") {
            o.emulated = true;
            source = true;
        } else if (a == "--camera") {
            source = true;
            if (i + 1 < argc && argv[i + 1][0] != '-') o.serial = argv[++i];
        } else if (a == "--map") {
            o.map = value("--map");
        } else if (a == "--seconds") {
            o.seconds = number("--seconds", value("--seconds"));
        } else if (a == "--loop-hz") {
            o.loop_hz = number("--loop-hz", value("--loop-hz"));
        } else if (a == "--route-m") {
            o.route_m = number("--route-m", value("--route-m"));
        } else if (a == "--controller") {
            o.controller = value("--controller");
        } else if (a == "--unpinned") {
            o.unpinned = true;
        } else {
            usage(("unknown argument " + a).c_str());
        }
    }
    if (!source) usage("choose --emulated or --camera");
    if (!(o.loop_hz > 0.0 && o.loop_hz <= 1000.0)) usage("--loop-hz must be in (0, 1000]");
    return o;
}

// Exits with the library's message when a call fails.
void check(FsStatus status, const char* what) {
    if (status < 0) {
        std::fprintf(stderr, "robot_node: %s: %s (%s)\n", what, fs_last_error(),
                     fs_status_name(status));
        std::exit(1);
    }
}

bool file_exists(const std::string& path) { return std::ifstream(path).good(); }

// The node's own work between two reads of fastslow: here, dead-reckoning a pose.
struct Odometry {
    double x_m = 0.0;
    void step(double dt_s, double speed_mps) { x_m += speed_mps * dt_s; }
};

}  // namespace

int main(int argc, char** argv) {
    const Options opt = parse(argc, argv);
    struct sigaction sa {};
    sa.sa_handler = on_signal;
    sigemptyset(&sa.sa_mask);
    sigaction(SIGINT, &sa, nullptr);
    sigaction(SIGTERM, &sa, nullptr);

    // A map from an earlier start is reused; without one, this start builds it.
    FsDatabase* map = nullptr;
    const bool have_map = file_exists(opt.map);
    if (have_map) {
        check(fs_database_load(opt.map.c_str(), &map), "loading the map");
        uint64_t refs = 0;
        check(fs_database_len(map, &refs), "map size");
        std::printf("loaded map %s: %llu places; matching live\n", opt.map.c_str(),
                    static_cast<unsigned long long>(refs));
    } else {
        std::printf("no map at %s: building it on this traversal\n", opt.map.c_str());
    }

    FsConfig* config = fs_config_new();
    if (config == nullptr) check(FS_ERR_PANIC, "creating the configuration");
    if (opt.emulated) {
        FsSimOptions sim;
        check(fs_sim_options_default(&sim), "simulator defaults");
        sim.route_length_m = opt.route_m;
        sim.noise_seed = have_map ? 2 : 1;  // another drive down the same corridor
        check(fs_config_source_simulator(config, &sim, FS_PACING_AS_FAST_AS_POSSIBLE),
              "simulator source");
    } else {
        check(fs_config_source_camera(config, opt.serial.empty() ? nullptr : opt.serial.c_str()),
              "camera source");
    }
    check(fs_config_set_controller(config, opt.controller.c_str()), "controller");
    FsMatcherOptions matcher;
    check(fs_matcher_options_default(&matcher), "matcher defaults");
    matcher.mode = have_map ? FS_MODE_QUERY : FS_MODE_BUILD;
    matcher.top_k = 3;
    check(fs_config_set_matcher(config, &matcher), "matcher");
    if (map != nullptr) {
        check(fs_config_set_database(config, map), "map");  // the config keeps a copy
        fs_database_free(map);
        map = nullptr;
    }
    check(fs_config_set_unpinned(config, opt.unpinned), "placement");

    FsPipeline* pipeline = nullptr;
    check(fs_pipeline_start(config, &pipeline), "starting the pipeline");
    fs_config_free(config);

    uint32_t refr_bp = 0;
    check(fs_bias_address("RefrBp", &refr_bp), "bias address");

    using clock = std::chrono::steady_clock;
    const auto period = std::chrono::duration_cast<clock::duration>(
        std::chrono::duration<double>(1.0 / opt.loop_hz));
    const auto started = clock::now();
    auto next_tick = started;
    auto next_print = started + std::chrono::seconds(1);
    uint64_t ticks = 0, late_ticks = 0, stored = 0, matched = 0, updates = 0;
    double worst_lateness_ms = 0.0;
    FsMatchResult last_match{};
    FsControlUpdate last_update{};
    bool have_update = false;
    Odometry odometry;

    while (!g_stop.load(std::memory_order_relaxed)) {
        // 1. Everything fastslow produced since the last tick (never blocks).
        FsMatchResult m;
        FsStatus s;
        while ((s = fs_pipeline_poll_match(pipeline, &m)) == FS_OK) {
            if (m.stored_as >= 0) {
                ++stored;
            } else if (m.len > 0) {
                ++matched;
                last_match = m;
            }
        }
        check(s, "polling matches");
        const bool stopped = s == FS_STOPPED;
        FsControlUpdate u;
        while ((s = fs_pipeline_poll_control(pipeline, &u)) == FS_OK) {
            ++updates;
            last_update = u;
            have_update = true;
        }
        check(s, "polling controller updates");
        if (stopped) {
            std::fprintf(stderr, "robot_node: the pipeline stopped on its own\n");
            break;
        }

        // 2. The node's own work.
        odometry.step(1.0 / opt.loop_hz, 1.0);

        // 3. Once a second: what the node knows.
        FsStats stats;
        check(fs_pipeline_stats(pipeline, &stats), "statistics");
        const auto now = clock::now();
        if (now >= next_print) {
            next_print += std::chrono::seconds(1);
            double amps = 0.0;
            if (have_update)
                check(fs_bias_current_amperes(refr_bp, last_update.bias_words[refr_bp], &amps),
                      "RefrBp current");
            std::printf("camera %6.2f s | rate %.2e ev/s | RefrBp %.3g A | refs %llu",
                        static_cast<double>(stats.device_time_us) / 1e6, stats.last_rate_hz, amps,
                        static_cast<unsigned long long>(stored));
            if (matched > 0)
                std::printf(" | frame %.2f s -> place #%llu (d=%.3f)",
                            static_cast<double>(last_match.frame_start_us) / 1e6,
                            static_cast<unsigned long long>(last_match.top[0].reference),
                            last_match.top[0].distance);
            std::printf("\n");
            std::fflush(stdout);
        }
        if (opt.seconds > 0.0 && static_cast<double>(stats.device_time_us) >= opt.seconds * 1e6)
            break;

        // 4. Sleep to the next tick; a late tick is counted, not caught up.
        ++ticks;
        next_tick += period;
        const auto after = clock::now();
        if (after > next_tick) {
            const double late_ms =
                std::chrono::duration<double, std::milli>(after - next_tick).count();
            if (late_ms > worst_lateness_ms) worst_lateness_ms = late_ms;
            ++late_ticks;
            next_tick = after;
        }
        std::this_thread::sleep_until(next_tick);
    }
    const bool interrupted = g_stop.load();

    FsStats final_stats;
    check(fs_pipeline_stop(pipeline, &final_stats), "stopping the pipeline");
    if (!have_map) {
        FsDatabase* built = nullptr;
        check(fs_pipeline_take_database(pipeline, &built), "taking the built map");
        uint64_t refs = 0;
        check(fs_database_len(built, &refs), "map size");
        if (refs > 0) {
            check(fs_database_save(built, opt.map.c_str()), "saving the map");
            std::printf("saved map %s: %llu places\n", opt.map.c_str(),
                        static_cast<unsigned long long>(refs));
        }
        fs_database_free(built);
    }
    fs_pipeline_free(pipeline);

    const double wall_s = std::chrono::duration<double>(clock::now() - started).count();
    std::printf(
        "%s after %.1f s (camera %.2f s): %llu events, %llu windows, %llu controller updates, "
        "%llu bias writes acked, %llu frames (%llu rejected), %llu stored, %llu matched; "
        "drops: controller %llu, matcher %llu, results %llu, updates %llu, bias commands %llu; "
        "loop %llu ticks at %.0f Hz, %llu late (worst %.2f ms)\n",
        interrupted ? "interrupted" : "done", wall_s,
        static_cast<double>(final_stats.device_time_us) / 1e6,
        static_cast<unsigned long long>(final_stats.events),
        static_cast<unsigned long long>(final_stats.windows),
        static_cast<unsigned long long>(updates),
        static_cast<unsigned long long>(final_stats.bias_writes_acked),
        static_cast<unsigned long long>(final_stats.frames),
        static_cast<unsigned long long>(final_stats.frames_rejected),
        static_cast<unsigned long long>(stored), static_cast<unsigned long long>(matched),
        static_cast<unsigned long long>(final_stats.controller_dropped_events),
        static_cast<unsigned long long>(final_stats.matcher_dropped_events),
        static_cast<unsigned long long>(final_stats.match_results_dropped),
        static_cast<unsigned long long>(final_stats.control_updates_dropped),
        static_cast<unsigned long long>(final_stats.bias_commands_dropped),
        static_cast<unsigned long long>(ticks), opt.loop_hz,
        static_cast<unsigned long long>(late_ticks), worst_lateness_ms);
    // A run that saw no results (and was not interrupted) is a failure worth an exit code.
    if (!interrupted && (updates == 0 || (have_map ? matched == 0 : stored == 0))) {
        std::fprintf(stderr, "robot_node: no %s results\n", have_map ? "match" : "map");
        return 1;
    }
    return 0;
}
