//! The C API called from Rust as a C caller would: null pointers, bad paths and names, status
//! codes and last-error text, the handle life cycle, and full emulated runs that build a map,
//! save it, load it and match against it.

use std::ffi::{CStr, CString, c_char};
use std::ptr::{null, null_mut};
use std::time::{Duration, Instant};

use fastslow::capi::*;

fn last_error() -> String {
    // SAFETY: fs_last_error never returns null; the string lives until the next failing call
    // on this thread.
    unsafe { CStr::from_ptr(fs_last_error()) }
        .to_string_lossy()
        .into_owned()
}

/// Asserts `status` and that the last error mentions `needle`.
#[track_caller]
fn assert_err(status: FsStatus, expected: FsStatus, needle: &str) {
    assert_eq!(status, expected, "last error: {}", last_error());
    let message = last_error();
    assert!(
        message.contains(needle),
        "{message:?} does not mention {needle:?}"
    );
    assert!(!message.contains('\n'), "{message:?} is not one line");
}

fn c(s: &str) -> CString {
    CString::new(s).unwrap()
}

fn temp_dir(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("fastslow-capi-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A config on the synthetic emulated camera, unpinned, as fast as possible.
fn synthetic_config(mode: u32) -> *mut FsConfig {
    let config = fs_config_new();
    assert!(!config.is_null());
    // SAFETY: `config` is a live handle; the options struct is a local.
    unsafe {
        assert_eq!(
            fs_config_source_synthetic(config, 2_000_000, FS_PACING_AS_FAST_AS_POSSIBLE),
            FsStatus::FsOk
        );
        assert_eq!(fs_config_set_unpinned(config, true), FsStatus::FsOk);
        let mut m = std::mem::zeroed::<FsMatcherOptions>();
        assert_eq!(fs_matcher_options_default(&mut m), FsStatus::FsOk);
        m.mode = mode;
        m.top_k = 3;
        assert_eq!(fs_config_set_matcher(config, &m), FsStatus::FsOk);
    }
    config
}

fn start(config: *const FsConfig) -> *mut FsPipeline {
    let mut p = null_mut();
    // SAFETY: `config` is live, `p` a local out-pointer.
    let status = unsafe { fs_pipeline_start(config, &mut p) };
    assert_eq!(status, FsStatus::FsOk, "{}", last_error());
    assert!(!p.is_null());
    p
}

/// Waits for `n` match results, returning them.
fn wait_matches(p: *mut FsPipeline, n: usize) -> Vec<FsMatchResult> {
    let mut out = Vec::new();
    let t0 = Instant::now();
    while out.len() < n && t0.elapsed() < Duration::from_secs(30) {
        let mut m = FsMatchResult::default();
        // SAFETY: `p` is live, `m` a local.
        match unsafe { fs_pipeline_wait_match(p, 500_000, &mut m) } {
            FsStatus::FsOk => out.push(m),
            FsStatus::FsNone => {}
            other => panic!("wait_match: {other:?}: {}", last_error()),
        }
    }
    out
}

#[test]
fn null_pointers_are_refused_with_the_argument_named() {
    let name = c("fast-slow");
    let mut status_out = 0u32;
    let mut stats = FsStats::default();
    let mut m = FsMatchResult::default();
    let mut db: *mut FsDatabase = null_mut();
    let mut p: *mut FsPipeline = null_mut();
    let mut len = 0u64;
    let config = fs_config_new();
    // SAFETY: every pointer is null or a live local/handle; null is what is tested.
    unsafe {
        assert_err(
            fs_config_source_synthetic(null_mut(), 0, 0),
            FsStatus::FsErrNull,
            "config",
        );
        assert_err(
            fs_config_set_controller(null_mut(), name.as_ptr()),
            FsStatus::FsErrNull,
            "config",
        );
        assert_err(
            fs_config_set_controller(config, null()),
            FsStatus::FsErrNull,
            "controller name",
        );
        assert_err(
            fs_config_set_matcher(config, null()),
            FsStatus::FsErrNull,
            "options",
        );
        assert_err(
            fs_config_set_database(config, null()),
            FsStatus::FsErrNull,
            "database",
        );
        assert_err(
            fs_config_source_file(config, null(), 0),
            FsStatus::FsErrNull,
            "path",
        );
        assert_err(
            fs_sim_options_default(null_mut()),
            FsStatus::FsErrNull,
            "out",
        );
        assert_err(
            fs_pipeline_start(null(), &mut p),
            FsStatus::FsErrNull,
            "config",
        );
        assert_err(
            fs_pipeline_start(config, null_mut()),
            FsStatus::FsErrNull,
            "out",
        );
        assert_err(
            fs_pipeline_poll_match(null_mut(), &mut m),
            FsStatus::FsErrNull,
            "pipeline",
        );
        assert_err(
            fs_pipeline_wait_control(null_mut(), 0, null_mut()),
            FsStatus::FsErrNull,
            "pipeline",
        );
        assert_err(
            fs_pipeline_stats(null(), &mut stats),
            FsStatus::FsErrNull,
            "pipeline",
        );
        assert_err(fs_pipeline_state(null()), FsStatus::FsErrNull, "pipeline");
        assert_err(
            fs_pipeline_stop(null_mut(), null_mut()),
            FsStatus::FsErrNull,
            "pipeline",
        );
        assert_err(
            fs_pipeline_swap_controller(null_mut(), name.as_ptr()),
            FsStatus::FsErrNull,
            "pipeline",
        );
        assert_err(
            fs_pipeline_set_mode(null_mut(), FS_MODE_QUERY),
            FsStatus::FsErrNull,
            "pipeline",
        );
        assert_err(
            fs_pipeline_take_database(null_mut(), &mut db),
            FsStatus::FsErrNull,
            "pipeline",
        );
        assert_err(fs_database_new(null_mut()), FsStatus::FsErrNull, "out");
        assert_err(
            fs_database_load(null(), &mut db),
            FsStatus::FsErrNull,
            "path",
        );
        assert_err(
            fs_database_save(null(), name.as_ptr()),
            FsStatus::FsErrNull,
            "database",
        );
        assert_err(
            fs_database_len(null(), &mut len),
            FsStatus::FsErrNull,
            "database",
        );
        assert_err(
            fs_bias_address(null(), &mut status_out),
            FsStatus::FsErrNull,
            "bias name",
        );
        assert_err(
            fs_bias_current_amperes(8, 0, null_mut()),
            FsStatus::FsErrNull,
            "out_amperes",
        );
        // Freeing null is a no-op.
        fs_config_free(null_mut());
        fs_database_free(null_mut());
        fs_pipeline_free(null_mut());
        fs_config_free(config);
    }
    assert!(
        db.is_null() && p.is_null(),
        "out-pointers untouched on error"
    );
}

#[test]
fn bad_names_constants_and_paths_are_refused_with_one_line_messages() {
    let config = fs_config_new();
    let dir = temp_dir("bad");
    let missing = c(dir.join("no-such-map.fsdb").to_str().unwrap());
    let garbage_path = dir.join("garbage.bin");
    std::fs::write(&garbage_path, b"this is not a recording at all").unwrap();
    let garbage = c(garbage_path.to_str().unwrap());
    let not_utf8 = [0xffu8 as c_char, 0xfe_u8 as c_char, 0];
    let mut db: *mut FsDatabase = null_mut();
    let mut p: *mut FsPipeline = null_mut();
    // SAFETY: live handles, NUL-terminated strings, local out-pointers.
    unsafe {
        assert_err(
            fs_pipeline_start(config, &mut p),
            FsStatus::FsErrState,
            "no event source",
        );
        assert_err(
            fs_config_set_controller(config, c("fast-and-furious").as_ptr()),
            FsStatus::FsErrController,
            "fast-and-furious",
        );
        assert_err(
            fs_config_set_controller(config, not_utf8.as_ptr()),
            FsStatus::FsErrInvalidArgument,
            "UTF-8",
        );
        assert_err(
            fs_config_source_synthetic(config, 0, 7),
            FsStatus::FsErrInvalidArgument,
            "pacing 7",
        );
        let mut m = FsMatcherOptions {
            mode: 9,
            top_k: 1,
            max_references: 10,
            quantized: 0,
        };
        assert_err(
            fs_config_set_matcher(config, &m),
            FsStatus::FsErrInvalidArgument,
            "mode 9",
        );
        m.mode = FS_MODE_QUERY;
        m.top_k = 9;
        assert_err(
            fs_config_set_matcher(config, &m),
            FsStatus::FsErrInvalidArgument,
            "top_k 9",
        );
        let mut sim = FsSimOptions {
            world_seed: 1,
            noise_seed: 1,
            brightness: 3,
            route_length_m: 10.0,
            speed_mps: 1.0,
        };
        assert_err(
            fs_config_source_simulator(config, &sim, 0),
            FsStatus::FsErrInvalidArgument,
            "brightness 3",
        );
        // A speed the simulator refuses: accepted by the config, refused at start.
        sim.brightness = FS_SIM_BRIGHTNESS_LOW;
        sim.speed_mps = 50.0;
        assert_eq!(
            fs_config_source_simulator(config, &sim, FS_PACING_AS_FAST_AS_POSSIBLE),
            FsStatus::FsOk
        );
        assert_err(
            fs_pipeline_start(config, &mut p),
            FsStatus::FsErrInvalidArgument,
            "speed 50",
        );
        assert_err(
            fs_database_load(missing.as_ptr(), &mut db),
            FsStatus::FsErrIo,
            "no-such-map.fsdb",
        );
        assert_err(
            fs_database_load(garbage.as_ptr(), &mut db),
            FsStatus::FsErrIo,
            "garbage.bin",
        );
        assert_err(
            fs_config_source_file(config, missing.as_ptr(), FS_PACING_REAL_TIME),
            FsStatus::FsErrIo,
            "no-such-map.fsdb",
        );
        assert_eq!(
            fs_config_source_file(config, garbage.as_ptr(), FS_PACING_REAL_TIME),
            FsStatus::FsOk
        );
        assert_err(
            fs_pipeline_start(config, &mut p),
            FsStatus::FsErrIo,
            "garbage.bin",
        );
        // No DAVIS346 with this serial is on any bus here.
        assert_eq!(
            fs_config_source_camera(config, c("NOSUCH01").as_ptr()),
            FsStatus::FsOk
        );
        let status = fs_pipeline_start(config, &mut p);
        assert_eq!(status, FsStatus::FsErrCamera, "{}", last_error());
        assert!(!last_error().is_empty());
        let mut addr = 0;
        assert_err(
            fs_bias_address(c("NoSuchBias").as_ptr(), &mut addr),
            FsStatus::FsErrInvalidArgument,
            "NoSuchBias",
        );
        let mut amps = 0.0;
        assert_err(
            fs_bias_current_amperes(99, 0, &mut amps),
            FsStatus::FsErrInvalidArgument,
            "address 99",
        );
        fs_config_free(config);
    }
    assert!(db.is_null() && p.is_null());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bias_helpers_name_address_and_current() {
    let mut addr = 0u32;
    let mut amps = 0.0f64;
    // SAFETY: NUL-terminated strings, local out-pointers; fs_bias_name returns static strings.
    unsafe {
        assert_eq!(
            fs_bias_address(c("refrbp").as_ptr(), &mut addr),
            FsStatus::FsOk
        );
        let name = CStr::from_ptr(fs_bias_name(addr));
        assert_eq!(name.to_str().unwrap(), "RefrBp");
        assert_eq!(addr, 16);
        assert!(fs_bias_name(5).is_null(), "no bias at address 5");
        assert!(fs_bias_name(u32::MAX).is_null());
        let word = fastslow::davis346::bias::BiasSet::jaer_defaults()
            .word(fastslow::davis346::bias::BiasAddress::RefrBp);
        assert_eq!(
            fs_bias_current_amperes(addr, word, &mut amps),
            FsStatus::FsOk
        );
        assert!(amps > 1e-12 && amps < 1e-6, "{amps}");
    }
}

#[test]
fn a_synthetic_run_builds_a_map_that_a_second_run_loads_and_matches() {
    let dir = temp_dir("map");
    let map_path = c(dir.join("bar.fsdb").to_str().unwrap());

    // Run 1: build mode, then a switch to query mode against what was built.
    let config = synthetic_config(FS_MODE_BUILD);
    let p = start(config);
    // SAFETY: `config` is live and no longer needed.
    unsafe { fs_config_free(config) };
    let built = wait_matches(p, 20);
    assert_eq!(built.len(), 20, "{}", last_error());
    for (i, m) in built.iter().enumerate() {
        assert_eq!(m.stored_as, i as i64);
        assert_eq!(m.len, 0);
    }
    let mut u = std::mem::MaybeUninit::<FsControlUpdate>::uninit();
    let mut stats = FsStats::default();
    let mut db: *mut FsDatabase = null_mut();
    // SAFETY: `p` is live; out-pointers are locals.
    unsafe {
        assert_eq!(
            fs_pipeline_wait_control(p, 5_000_000, u.as_mut_ptr()),
            FsStatus::FsOk
        );
        let u = u.assume_init();
        assert!(u.rate_hz > 0.0 && u.window_span_us > 0, "{u:?}");
        assert_eq!(u.closed_by, FS_CLOSED_BY_CAMERA);
        assert!(u.bias_words.iter().any(|&w| w != 0));
        assert_eq!(fs_pipeline_state(p), FsStatus::FsOk);
        assert_err(
            fs_pipeline_take_database(p, &mut db),
            FsStatus::FsErrState,
            "running",
        );
        assert_eq!(
            fs_pipeline_swap_controller(p, c("pxth").as_ptr()),
            FsStatus::FsOk
        );
        assert_err(
            fs_pipeline_swap_controller(p, c("nope").as_ptr()),
            FsStatus::FsErrController,
            "nope",
        );
        assert_err(
            fs_pipeline_set_mode(p, 5),
            FsStatus::FsErrInvalidArgument,
            "mode 5",
        );
        assert_eq!(fs_pipeline_set_mode(p, FS_MODE_QUERY), FsStatus::FsOk);
    }
    let mut queried = Vec::new();
    let t0 = Instant::now();
    while queried.is_empty() && t0.elapsed() < Duration::from_secs(30) {
        queried.extend(wait_matches(p, 1).into_iter().filter(|m| m.stored_as < 0));
    }
    let q = queried.first().expect("a query result");
    assert!(q.len >= 1 && q.len <= 3, "{q:?}");
    assert!(q.top[0].distance.is_finite());
    assert!(
        q.top[..q.len as usize]
            .windows(2)
            .all(|w| w[0].distance <= w[1].distance)
    );
    // SAFETY: `p` is live; out-pointers are locals; `db` is freed once.
    unsafe {
        assert_eq!(fs_pipeline_stats(p, &mut stats), FsStatus::FsOk);
        assert!(stats.events > 0 && stats.windows > 0 && stats.references_stored >= 20);
        assert!(stats.matches >= 1 && stats.frames >= 21, "{stats:?}");
        let mut final_stats = FsStats::default();
        assert_eq!(fs_pipeline_stop(p, &mut final_stats), FsStatus::FsOk);
        assert!(final_stats.events >= stats.events);
        let mut after = FsStats::default();
        assert_eq!(fs_pipeline_stats(p, &mut after), FsStatus::FsOk);
        assert_eq!(after, final_stats, "stats after stop are the final ones");
        assert_eq!(fs_pipeline_state(p), FsStatus::FsStopped);
        let mut m = FsMatchResult::default();
        assert_err(
            fs_pipeline_poll_match(p, &mut m),
            FsStatus::FsErrState,
            "stopped",
        );
        assert_err(
            fs_pipeline_stop(p, null_mut()),
            FsStatus::FsErrState,
            "already stopped",
        );
        assert_eq!(fs_pipeline_take_database(p, &mut db), FsStatus::FsOk);
        assert_err(
            fs_pipeline_take_database(p, &mut db),
            FsStatus::FsErrState,
            "already taken",
        );
        fs_pipeline_free(p);
        let mut len = 0;
        let mut dim = 0;
        assert_eq!(fs_database_len(db, &mut len), FsStatus::FsOk);
        assert_eq!(fs_database_dim(db, &mut dim), FsStatus::FsOk);
        assert_eq!(len, final_stats.references_stored);
        assert_eq!(dim, fastslow::vpr::SEED_DESCRIPTOR_LEN as u64);
        assert_eq!(fs_database_save(db, map_path.as_ptr()), FsStatus::FsOk);
        fs_database_free(db);
    }

    // Run 2: the saved map, loaded, in query mode from the start.
    let mut loaded: *mut FsDatabase = null_mut();
    let mut len = 0;
    // SAFETY: NUL-terminated path, local out-pointers.
    unsafe {
        assert_eq!(
            fs_database_load(map_path.as_ptr(), &mut loaded),
            FsStatus::FsOk
        );
        assert_eq!(fs_database_len(loaded, &mut len), FsStatus::FsOk);
    }
    assert!(len >= 20);
    let config = synthetic_config(FS_MODE_QUERY);
    // SAFETY: live handles; the config keeps its own copy of the database.
    unsafe {
        assert_eq!(fs_config_set_database(config, loaded), FsStatus::FsOk);
        fs_database_free(loaded);
    }
    let p = start(config);
    // SAFETY: `config` is live and no longer needed.
    unsafe { fs_config_free(config) };
    let results = wait_matches(p, 5);
    assert_eq!(results.len(), 5);
    for m in &results {
        assert_eq!(m.stored_as, -1);
        assert_eq!(m.len, 3, "three of {len} references");
        assert!(m.top.iter().take(3).all(|c| c.reference < len));
    }
    // SAFETY: `p` is live and freed once (freeing a running pipeline stops it).
    unsafe { fs_pipeline_free(p) };
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_simulator_drives_the_emulated_camera_through_the_c_api() {
    let config = fs_config_new();
    let mut sim = std::mem::MaybeUninit::<FsSimOptions>::uninit();
    // SAFETY: live handle, local out-pointers.
    let p = unsafe {
        assert_eq!(fs_sim_options_default(sim.as_mut_ptr()), FsStatus::FsOk);
        let mut sim = sim.assume_init();
        sim.route_length_m = 5.0;
        assert_eq!(
            fs_config_source_simulator(config, &sim, FS_PACING_AS_FAST_AS_POSSIBLE),
            FsStatus::FsOk
        );
        assert_eq!(fs_config_set_unpinned(config, true), FsStatus::FsOk);
        let p = start(config);
        fs_config_free(config);
        p
    };
    let mut u = std::mem::MaybeUninit::<FsControlUpdate>::uninit();
    let mut stats = FsStats::default();
    // SAFETY: `p` is live; out-pointers are locals.
    unsafe {
        assert_eq!(
            fs_pipeline_wait_control(p, 30_000_000, u.as_mut_ptr()),
            FsStatus::FsOk,
            "{}",
            last_error()
        );
        assert!(u.assume_init().window_events > 0);
        assert_eq!(fs_pipeline_stop(p, &mut stats), FsStatus::FsOk);
        fs_pipeline_free(p);
    }
    assert!(stats.events > 0 && stats.windows >= 1, "{stats:?}");
}

#[test]
fn a_recording_replays_through_the_c_api_and_the_state_says_when_it_is_played() {
    let dir = temp_dir("rec");
    let path = dir.join("bar.fsrec");
    let status = std::process::Command::new(env!("CARGO_BIN_EXE_fastslow"))
        .args([
            "record",
            "--emulated",
            "--seconds",
            "0.5",
            "--rate-hz",
            "200000",
            "--out",
        ])
        .arg(&path)
        .status()
        .unwrap();
    assert!(status.success());
    let c_path = c(path.to_str().unwrap());
    let config = fs_config_new();
    // SAFETY: live handle, NUL-terminated path.
    unsafe {
        assert_eq!(
            fs_config_source_file(config, c_path.as_ptr(), FS_PACING_AS_FAST_AS_POSSIBLE),
            FsStatus::FsOk
        );
        assert_eq!(fs_config_set_unpinned(config, true), FsStatus::FsOk);
    }
    let p = start(config);
    // SAFETY: `config` is live and no longer needed.
    unsafe { fs_config_free(config) };
    let t0 = Instant::now();
    // SAFETY: `p` is live.
    while unsafe { fs_pipeline_state(p) } == FsStatus::FsOk {
        assert!(
            t0.elapsed() < Duration::from_secs(20),
            "the replay never finished"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    std::thread::sleep(Duration::from_millis(300)); // the last batches through the stages
    let mut stats = FsStats::default();
    // SAFETY: `p` is live and freed once.
    unsafe {
        assert_eq!(fs_pipeline_stop(p, &mut stats), FsStatus::FsOk);
        fs_pipeline_free(p);
    }
    // 0.5 s at 200 k events/s, replayed once.
    assert!((80_000..=110_000).contains(&stats.events), "{stats:?}");
    assert!(stats.frames > 3, "{stats:?}");
    let _ = std::fs::remove_dir_all(&dir);
}
