//! Slow cases: where the piston is slow against the sound speed the axisymmetric and
//! lumped gas models must agree (physics.md). Source: the lumped model (same
//! mechanics, valves and control code); tolerances from the issue: exit speed 2%,
//! peak cushion pressure 10%.

use catapult::case::{Case, Fidelity};
use catapult::solver::{run, RunHooks, RunOutput};

fn both(case: &Case) -> (RunOutput, RunOutput) {
    let mut lumped = case.clone();
    lumped.solver.fidelity = Fidelity::Lumped;
    let mut field = case.clone();
    field.solver.fidelity = Fidelity::Axisymmetric;
    let hooks = RunHooks::default();
    (
        run(&lumped, &hooks).expect("lumped run"),
        run(&field, &hooks).expect("axisymmetric run"),
    )
}

fn compare(label: &str, case: &Case) {
    let (lumped, field) = both(case);
    let (l, f) = (&lumped.result.metrics, &field.result.metrics);
    println!("{label}: lumped {l:?}\n{label}: axisym {f:?}\n{label}: stats {:?}", field.result.stats);
    let exit = (
        l.uav_exit_speed.expect("lumped releases"),
        f.uav_exit_speed.expect("axisymmetric releases"),
    );
    assert!((exit.1 / exit.0 - 1.0).abs() < 0.02, "{label}: exit speed {exit:?}");
    let peak = (l.peak_cushion_pressure, f.peak_cushion_pressure);
    assert!((peak.1 / peak.0 - 1.0).abs() < 0.10, "{label}: peak cushion pressure {peak:?}");
}

/// The reference case of the paper.
#[test]
fn reference_case_agrees_with_the_lumped_model() {
    let mut case = Case::reference();
    case.solver.t_end = 0.5;
    compare("reference", &case);
}
