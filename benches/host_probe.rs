//! Prints the host probe (`common/probe.rs`) five times, 0.5 s each: how much of its core the
//! host leaves this VM right now, for labelling the readings of other benches.
//! `cargo bench --bench host_probe`.

#[path = "common/probe.rs"]
mod probe;

fn main() {
    for _ in 0..5 {
        println!("{}", probe::line());
    }
}
