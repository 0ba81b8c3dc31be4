//! A telemetry sink that cannot keep up ends the run in a controlled way (issue 10, item
//! 2; RELIABILITY "nothing already logged is lost"): in real time the loops never wait for
//! the sink, so records it cannot take are dropped, and a dropped record ends the run at
//! once as an I/O error (`io_error`, exit code 4 from the CLI), through the same stop
//! sequence as every other ending, instead of running on with holes in its log.

use std::sync::atomic::AtomicI32;
use std::time::Duration;

use fulcrum_host::{Registry, Scene};
use fulcrum_runtime::{Ended, Record, Sink};
use fulcrum_tests::{build_dir, repo_root};

/// Takes 30 ms per record: three optimizer periods.
struct SlowSink {
    records: u64,
    flushed: bool,
}

impl Sink for SlowSink {
    fn record(&mut self, _r: &Record) {
        std::thread::sleep(Duration::from_millis(30));
        self.records += 1;
    }
    fn flush(&mut self) {
        self.flushed = true;
    }
}

#[test]
fn a_sink_that_cannot_keep_up_ends_the_run_as_an_io_error_and_the_stop_runs() {
    let mut scene = Scene::load(&repo_root().join("tasks/suture_slu.toml")).unwrap();
    scene.plugin_path.push(build_dir());
    let mut registry = Registry::new();
    let overrides = fulcrum_launch::Overrides {
        duration: Some(10.0),
        realtime: true,
        ..Default::default()
    };
    let mut launch = fulcrum_launch::prepare(&scene, &mut registry, &overrides).unwrap();
    assert!(launch.realtime);
    // A small channel, so that it fills in a fraction of a second.
    launch.config.telemetry_capacity = 4;
    let mut sink = SlowSink {
        records: 0,
        flushed: false,
    };
    let stop = AtomicI32::new(0);
    let wall = std::time::Instant::now();
    let report = fulcrum_runtime::run(
        launch.controller,
        launch.servo,
        fulcrum_runtime::Inputs::default(),
        &launch.start,
        launch.config,
        &mut sink,
        &stop,
    )
    .unwrap();
    let took = wall.elapsed();
    println!(
        "slow sink: ended {:?} at t = {} s after {took:?}, {} records taken, {} dropped",
        report.ended, report.end_t, sink.records, report.dropped
    );
    match &report.ended {
        Ended::IoError(e) => assert!(e.contains("could not keep up"), "{e}"),
        other => panic!("ended {other:?}, expected io_error"),
    }
    assert!(report.dropped > 0);
    // Stopped at the first drop, not at the end of the 10 s: the channel of 4 fills after
    // about 4 × 30 ms / (30 − 10) ms ≈ 0.06 s of run time; 2 s leaves room for a busy
    // machine.
    assert!(report.end_t < 2.0, "ended at t = {} s", report.end_t);
    assert!(sink.flushed, "the stop sequence flushes the sink");
    assert!(sink.records > 0);
}
