//! Runs the two reference scenes on the fixed-point scalar and prints their state hashes:
//! the same lines on every machine. Also shows the f64 run of the same scene, whose bits are
//! only reproducible for one storage order on one platform.
//!
//! `cargo run --release -p springlock-sim --example hashes`

use springlock_sim::Tick;
use springlock_sim::scenarios::{Scenario, cube_on_plate, spinning_bar};
use springlock_sim::{Error, Fixed, Pipeline, Scalar};

fn report<S: Scalar>(name: &str, mut scene: Scenario<S>, ticks: &[u64]) {
    for &tick in ticks {
        scene.run_to(Tick(tick));
        let w = scene.sim.world();
        println!(
            "{name:<14} {:<5} tick {tick:>4}  hash {:016x}  nodes {:>3}  springs {:>4}  \
             d {:+.6}  E {:.4}",
            S::NAME,
            w.state_hash(),
            w.nodes().len(),
            w.springs().len(),
            w.deformation().to_f64(),
            w.kinetic_energy().to_f64(),
        );
    }
}

fn main() -> Result<(), Error> {
    let ticks = [0, 60, 300, 600, 1200];
    report(
        "cube-on-plate",
        cube_on_plate::<Fixed>(Pipeline::standard)?,
        &ticks,
    );
    report(
        "cube-on-plate",
        cube_on_plate::<f64>(Pipeline::standard)?,
        &ticks,
    );
    report(
        "spinning-bar",
        spinning_bar::<Fixed>(Pipeline::standard)?,
        &ticks,
    );
    report(
        "spinning-bar",
        spinning_bar::<f64>(Pipeline::standard)?,
        &ticks,
    );
    Ok(())
}
