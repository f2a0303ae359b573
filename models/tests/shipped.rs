//! Every shipped blob loads with the controller's checked loader, carries its own name, and
//! decides on the probe observations exactly as recorded when it was exported.
#![allow(clippy::unwrap_used, clippy::panic)] // a test fails by panicking

use controller::Policy as _;

#[test]
fn every_shipped_model_loads_and_decides_as_recorded() {
    for model in models::ALL {
        let (mlp, info) =
            controller::blob::load(model.blob).unwrap_or_else(|e| panic!("{}: {e}", model.name));
        assert_eq!(info.name.as_str(), model.name);
        assert!(info.training.decision_steps > 0, "{}", model.name);
        assert!(model.card.contains(model.name), "{}: card", model.name);
        let recorded: Vec<usize> = model
            .decisions
            .lines()
            .map(|l| l.trim().parse().unwrap())
            .collect();
        assert_eq!(recorded.len(), models::PROBES, "{}", model.name);
        for (i, (obs, &want)) in models::probe_observations()
            .iter()
            .zip(&recorded)
            .enumerate()
        {
            let got = mlp.decide(obs).action.index();
            assert_eq!(got, want, "{}: probe {i}", model.name);
        }
    }
}

#[test]
fn every_shipped_int8_model_loads_and_decides_as_recorded() {
    for model in models::INT8 {
        let (q, info) =
            controller::quant::load(model.blob).unwrap_or_else(|e| panic!("{}: {e}", model.name));
        assert_eq!(info.name.as_str(), model.name);
        assert!(info.training.decision_steps > 0, "{}", model.name);
        assert!(model.card.contains(model.name), "{}: card", model.name);
        let mut decided = String::new();
        models::write_probe_decisions(&q, &mut decided).unwrap();
        assert_eq!(decided, model.decisions, "{}", model.name);
        // An int8 blob is not an f32 one.
        assert!(controller::blob::load(model.blob).is_err());
    }
}
