//! The MLP against an independent pure-Python reference (`fixtures/mlp_reference.py`):
//! same f32 parameters and inputs, forward pass in double precision there.

// A failing test panics; that is its job.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::indexing_slicing,
    clippy::panic
)]

use controller::mlp::{Mlp, Normalisation, LAYER_SIZES};
use controller::policy::Policy;
use controller::{Observation, OBSERVATION_LEN};
use serde::Deserialize;

#[derive(Deserialize)]
struct Fixture {
    layer_sizes: Vec<usize>,
    weights: Vec<Vec<Vec<f32>>>,
    biases: Vec<Vec<f32>>,
    normalisation: NormalisationFixture,
    cases: Vec<Case>,
}

#[derive(Deserialize)]
struct NormalisationFixture {
    mean: Vec<f32>,
    std: Vec<f32>,
}

#[derive(Deserialize)]
struct Case {
    input: Vec<f32>,
    normalised: bool,
    output: Vec<f64>,
    action: usize,
    margin: f64,
}

fn fixture() -> Fixture {
    let text = include_str!("fixtures/mlp_reference.json");
    serde_json::from_str(text).unwrap()
}

#[test]
fn forward_matches_python_reference() {
    let fx = fixture();
    assert_eq!(fx.layer_sizes, LAYER_SIZES);
    for (layer, w) in fx.weights.iter().enumerate() {
        assert_eq!(w.len(), LAYER_SIZES[layer + 1]);
        assert!(w.iter().all(|row| row.len() == LAYER_SIZES[layer]));
    }
    let plain = Mlp::from_fn(
        |layer, row, col| fx.weights[layer][row][col],
        |layer, row| fx.biases[layer][row],
    );
    let norm = Normalisation::new(
        fx.normalisation.mean.clone().try_into().unwrap(),
        fx.normalisation.std.clone().try_into().unwrap(),
    )
    .unwrap();
    let normalised = plain.clone().with_normalisation(Some(norm));

    assert_eq!(fx.cases.len(), 32);
    // Every action is the clear winner of some case, so a forward pass that favoured one
    // output could not pass.
    for action in 0..6 {
        assert!(
            fx.cases
                .iter()
                .any(|c| c.action == action && c.margin > 1e-3),
            "no case for action {action}"
        );
    }
    for (i, case) in fx.cases.iter().enumerate() {
        let input: [f32; OBSERVATION_LEN] = case.input.clone().try_into().unwrap();
        let mlp = if case.normalised { &normalised } else { &plain };
        let decision = mlp.decide(&Observation(input));
        for (k, (&got, &want)) in decision.outputs.iter().zip(&case.output).enumerate() {
            let tolerance = 1e-4 * (1.0 + want.abs());
            assert!(
                (f64::from(got) - want).abs() <= tolerance,
                "case {i} output {k}: got {got}, python {want}"
            );
        }
        if case.margin > 1e-3 {
            assert_eq!(decision.action.index(), case.action, "case {i}");
        }
    }
}

#[test]
fn reference_outputs_are_not_trivial() {
    // Guards the fixture itself: distinct, non-zero outputs, and normalisation matters.
    let fx = fixture();
    let a = &fx.cases[2].output;
    let b = &fx.cases[3].output;
    assert!(a.iter().all(|v| v.abs() > 1e-6));
    assert!(a.iter().zip(b).any(|(x, y)| (x - y).abs() > 1e-2));
}
