//! The paper's numbers beside ours: its safety-shield table, and each of its claims with a
//! verdict from the study's data (reproduced, not reproduced, or reversed, with the
//! evidence). A verdict needs every seed of the variants it compares; until then it says
//! how many it has and shows the numbers so far.
//!
//! The rules (docs/DESIGN.md, "The study's verdicts", says when they were set): a
//! comparison is reproduced when the stratified bootstrap 95 % intervals over seeds of the
//! two sides do not overlap in the paper's direction, reversed when they do not overlap
//! the other way, not reproduced when they overlap (partly reproduced when a claim covers
//! several learners and they differ). Completed joins compare interquartile means over
//! seeds x load pairs; collision rates, decision steps and join distances compare means
//! over seeds x load pairs (decision steps and join distance first averaged over each
//! trial's completed joins at each pair). A threshold claim ("above 97.5 % at every load
//! pair") is checked on the per-pair means over seeds.

use std::fmt::Write as _;

use sim_bridge::scenario::LoadPair;

use super::report::{
    aggregate, mean_of, mean_with_ci, num_ci, pct, pct_ci, EventRow, StudyData, UNSHIELDED,
};
use crate::report::OutcomeKind;

/// The load pairs of the paper's safety-shield table.
pub const PAPER_SHIELD_LOADS: [LoadPair; 4] = [
    LoadPair::new(500, 2000),
    LoadPair::new(1000, 2000),
    LoadPair::new(1500, 2000),
    LoadPair::new(2000, 2000),
];

/// The paper's safety-shield table (its "Joining performance of algorithms after applying
/// a safety shield"), %: per algorithm trained without the penalty, success, failure,
/// collision and abandonment at [`PAPER_SHIELD_LOADS`].
pub const PAPER_SHIELD: [(&str, [[f64; 4]; 4]); 3] = [
    (
        "dqn",
        [
            [93.7, 93.3, 92.8, 91.6],
            [0.2, 0.2, 0.2, 0.1],
            [0.0, 0.0, 0.0, 0.0],
            [6.1, 6.5, 7.0, 8.3],
        ],
    ),
    (
        "ddqn",
        [
            [97.1, 96.3, 96.3, 95.5],
            [0.1, 0.3, 0.1, 0.2],
            [0.0, 0.0, 0.0, 0.0],
            [2.8, 3.4, 3.6, 4.3],
        ],
    ),
    (
        "ppo",
        [
            [94.4, 96.1, 96.9, 96.8],
            [0.4, 0.4, 0.3, 0.3],
            [0.0, 0.0, 0.0, 0.1],
            [5.2, 3.5, 2.8, 2.8],
        ],
    ),
];

const SHIELD_KINDS: [OutcomeKind; 4] = [
    OutcomeKind::Success,
    OutcomeKind::Failure,
    OutcomeKind::Collision,
    OutcomeKind::Abandoned,
];

/// The paper's condition for its shield table, and ours beside it.
const PAPER_SHIELD_CONDITION: &str = "paper-shield";
const OUR_SHIELD_CONDITION: &str = "substitute";

/// The safety-shield table: each variant trained without the penalty under the paper's
/// rule and under ours, beside the paper's numbers.
pub fn shield_table(md: &mut String, data: &StudyData) {
    let mut rows = String::new();
    for (algo, paper) in PAPER_SHIELD {
        let Some(v) = data.paper_variant(algo, false) else {
            continue;
        };
        for (kind, paper_row) in SHIELD_KINDS.iter().zip(paper) {
            let mut cells = Vec::new();
            for (load, paper_value) in PAPER_SHIELD_LOADS.iter().zip(paper_row) {
                let ours = |c| pct(data.mean_rate(&v.name, c, *load, *kind));
                cells.push(format!(
                    "{} / {} / {paper_value:.1}",
                    ours(PAPER_SHIELD_CONDITION),
                    ours(OUR_SHIELD_CONDITION)
                ));
            }
            let _ = writeln!(
                rows,
                "| {} ({} + {}) | {} | {} |",
                v.name,
                data.evaluated(&v.name, PAPER_SHIELD_CONDITION).count(),
                data.evaluated(&v.name, OUR_SHIELD_CONDITION).count(),
                kind.name(),
                cells.join(" | ")
            );
        }
    }
    if rows.is_empty() {
        return;
    }
    let heads: Vec<String> = PAPER_SHIELD_LOADS.iter().map(LoadPair::to_string).collect();
    let _ = writeln!(
        md,
        "## The safety shield (the paper's table)\n\nThe variants trained without the TTC \
         penalty, % of finished events, mean over seeds: under the paper's shield \
         (`{PAPER_SHIELD_CONDITION}`: a veto on its TTC rule) / under ours \
         (`{OUR_SHIELD_CONDITION}`: TTC and DRAC, a substitute action) / the paper's. The \
         seeds column counts the evaluations of each.\n\n| variant (seeds) | metric | {} |\n|---|---|{}",
        heads.join(" | "),
        "---:|".repeat(heads.len())
    );
    md.push_str(&rows);
    md.push('\n');
}

/// Where one interval lies against another.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Side {
    /// Wholly above.
    Above,
    /// Wholly below.
    Below,
    /// They overlap (or one is missing).
    Overlap,
}

fn side(a: Option<(f64, f64)>, b: Option<(f64, f64)>) -> Side {
    match (a, b) {
        (Some(a), Some(b)) if a.0 > b.1 => Side::Above,
        (Some(a), Some(b)) if a.1 < b.0 => Side::Below,
        _ => Side::Overlap,
    }
}

/// The verdict of a claim that one side lies `wanted` of the other for each of several
/// comparisons, from where their intervals lie.
fn directional(sides: &[Side], wanted: Side) -> String {
    let opposite = match wanted {
        Side::Above => Side::Below,
        _ => Side::Above,
    };
    let hits = sides.iter().filter(|s| **s == wanted).count();
    let against = sides.iter().filter(|s| **s == opposite).count();
    match (hits, against) {
        _ if sides.is_empty() => "not reproduced (no data)".into(),
        (h, _) if h == sides.len() => "reproduced".into(),
        (_, a) if a == sides.len() => "reversed".into(),
        (0, 0) => "not reproduced (the intervals overlap)".into(),
        (h, a) => format!(
            "partly reproduced ({h} of {} as the paper says, {a} the other way)",
            sides.len()
        ),
    }
}

/// A verdict, or how many seeds it still waits for.
fn verdict<S: Into<String>>(
    data: &StudyData,
    variants: &[&str],
    condition: &str,
    decide: impl FnOnce() -> S,
) -> String {
    let have: usize = variants
        .iter()
        .map(|v| data.evaluated(v, condition).count())
        .min()
        .unwrap_or(0);
    if have < data.seeds.len() {
        format!("pending ({have} of {} seeds)", data.seeds.len())
    } else {
        decide().into()
    }
}

/// The IQM interval of completed joins.
fn success_ci(data: &StudyData, variant: &str) -> (Option<f64>, Option<(f64, f64)>) {
    let a = aggregate(data, variant, UNSHIELDED, OutcomeKind::Success);
    (a.iqm, a.iqm_low.zip(a.iqm_high))
}

/// Every claim of the paper this study can check, with its verdict.
pub fn claims(md: &mut String, data: &StudyData) {
    md.push_str("## The paper's claims\n\n");
    let name = |algo: &str, ttc: bool| data.paper_variant(algo, ttc).map(|v| v.name.clone());
    let (Some(ppo), Some(dqn), Some(ddqn)) =
        (name("ppo", true), name("dqn", true), name("ddqn", true))
    else {
        md.push_str("The study lacks one of the paper's three learners with the penalty.\n");
        return;
    };

    // 1. PPO completes more joins than DQN and DDQN.
    let (p_iqm, p_ci) = success_ci(data, &ppo);
    let mut evidence = format!("PPO {} %", pct(p_iqm));
    let mut sides = Vec::new();
    for other in [&dqn, &ddqn] {
        let (o_iqm, o_ci) = success_ci(data, other);
        let _ = write!(evidence, ", {other} {} %", pct(o_iqm));
        sides.push(side(p_ci, o_ci));
    }
    let v = verdict(data, &[&ppo, &dqn, &ddqn], UNSHIELDED, || {
        directional(&sides, Side::Above)
    });
    let _ = writeln!(
        md,
        "- **PPO completes more joins than DQN and DDQN** (paper: PPO about 98 %, the others \
         lower). Ours, IQM over seeds x pairs without a shield: {evidence}. **{v}**."
    );

    // 2. PPO above 97.5 % at every pair, collisions below 1 %.
    let loads = data.loads(UNSHIELDED);
    let rates = |variant: &str, kind| -> Vec<f64> {
        loads
            .iter()
            .filter_map(|&l| data.mean_rate(variant, UNSHIELDED, l, kind))
            .collect()
    };
    let low = rates(&ppo, OutcomeKind::Success)
        .into_iter()
        .fold(f64::INFINITY, f64::min);
    let high = rates(&ppo, OutcomeKind::Collision)
        .into_iter()
        .fold(0.0, f64::max);
    let v = verdict(data, &[&ppo], UNSHIELDED, || {
        if low >= 0.975 && high < 0.01 {
            "reproduced"
        } else {
            "not reproduced"
        }
    });
    let _ = writeln!(
        md,
        "- **PPO completes more than 97.5 % of joins at every load pair with under 1 % \
         collisions** (paper). Ours: lowest pair {} %, highest collision rate {} %. **{v}**.",
        pct(low.is_finite().then_some(low)),
        pct(Some(high))
    );

    // 3. DQN and DDQN under 90 % at 2,000 veh/h on the platoon lane.
    let heavy: Vec<LoadPair> = loads
        .iter()
        .copied()
        .filter(|l| l.platoon_veh_per_h == 2000)
        .collect();
    let mut parts = Vec::new();
    let mut below = 0;
    let mut total = 0;
    for variant in [&dqn, &ddqn] {
        let values: Vec<String> = heavy
            .iter()
            .filter_map(|&l| data.mean_rate(variant, UNSHIELDED, l, OutcomeKind::Success))
            .map(|r| {
                total += 1;
                if r < 0.9 {
                    below += 1;
                }
                pct(Some(r))
            })
            .collect();
        if !values.is_empty() {
            parts.push(format!("{variant} {} %", values.join(", ")));
        }
    }
    let v = verdict(data, &[&dqn, &ddqn], UNSHIELDED, || match below {
        0 => "reversed (none under 90 %)",
        b if b == total => "reproduced",
        _ => "partly reproduced",
    });
    let _ = writeln!(
        md,
        "- **DQN and DDQN complete under 90 % of joins when the platoon lane carries 2,000 \
         veh/h** (paper). Ours, at {}: {}. **{v}**.",
        heavy
            .iter()
            .map(LoadPair::to_string)
            .collect::<Vec<_>>()
            .join(", "),
        parts.join("; ")
    );

    // 4. The TTC penalty lowers the collision rate.
    let mut parts = Vec::new();
    let mut sides = Vec::new();
    let mut involved = Vec::new();
    for algo in ["dqn", "ddqn", "ppo"] {
        let (Some(with), Some(without)) = (name(algo, true), name(algo, false)) else {
            continue;
        };
        let collisions = |variant: &str| {
            let a = aggregate(data, variant, UNSHIELDED, OutcomeKind::Collision);
            (a.mean, a.mean_low.zip(a.mean_high))
        };
        let ((a, a_ci), (b, b_ci)) = (collisions(&with), collisions(&without));
        if a.is_some() && b.is_some() {
            sides.push(side(a_ci, b_ci));
        }
        let show =
            |v: Option<f64>, ci: Option<(f64, f64)>| pct_ci(v, ci.map(|c| c.0), ci.map(|c| c.1));
        parts.push(format!(
            "{algo} {} % with, {} % without",
            show(a, a_ci),
            show(b, b_ci)
        ));
        involved.push(with);
        involved.push(without);
    }
    let refs: Vec<&str> = involved.iter().map(String::as_str).collect();
    let v = verdict(data, &refs, UNSHIELDED, || directional(&sides, Side::Below));
    let _ = writeln!(
        md,
        "- **The TTC penalty in the reward lowers the collision rate** (paper). Ours, mean \
         collision rate without a shield over seeds x pairs, with its 95 % interval: {}. **{v}**.",
        parts.join("; ")
    );

    // 5. The shield removes collisions, turning them into abandonment.
    let mut parts = Vec::new();
    let mut holds = true;
    let mut involved = Vec::new();
    for algo in ["dqn", "ddqn", "ppo"] {
        let Some(without) = name(algo, false) else {
            continue;
        };
        let at = |kind| {
            mean_of(
                PAPER_SHIELD_LOADS
                    .iter()
                    .filter_map(|&l| data.mean_rate(&without, PAPER_SHIELD_CONDITION, l, kind)),
            )
        };
        let (collision, abandoned) = (at(OutcomeKind::Collision), at(OutcomeKind::Abandoned));
        holds &= collision.is_some_and(|c| c < 0.001) && abandoned.is_some_and(|a| a > 0.0);
        parts.push(format!(
            "{without} {} % collisions, {} % abandoned",
            pct(collision),
            pct(abandoned)
        ));
        involved.push(without);
    }
    let refs: Vec<&str> = involved.iter().map(String::as_str).collect();
    let v = verdict(data, &refs, PAPER_SHIELD_CONDITION, || {
        if holds {
            "reproduced"
        } else {
            "not reproduced"
        }
    });
    let _ = writeln!(
        md,
        "- **The paper's shield brings collisions under 0.1 %, as abandoned joins** (paper, \
         its table). Ours, the variants without the penalty under its rule at its four pairs: \
         {}. **{v}**.",
        parts.join("; ")
    );

    // 6. and 7. PPO is more conservative: more decision steps, longer join distance.
    let steps = |e: &EventRow| Some(f64::from(e.decision_steps));
    let distance = |e: &EventRow| e.join_distance_m;
    let per_success =
        |variant: &str, value| mean_with_ci(&data.success_means(variant, UNSHIELDED, value));
    let (ps, qs, ds) = (
        per_success(&ppo, steps),
        per_success(&dqn, steps),
        per_success(&ddqn, steps),
    );
    let ratio = |a: Option<f64>, b: Option<f64>| a.zip(b).map(|(a, b)| a / b - 1.0);
    let (r1, r2) = (ratio(ps.0, qs.0), ratio(ps.0, ds.0));
    let v = verdict(data, &[&ppo, &dqn, &ddqn], UNSHIELDED, || {
        directional(&[side(ps.1, qs.1), side(ps.1, ds.1)], Side::Above)
    });
    let fmt = |x: Option<f64>| x.map_or_else(|| "-".into(), |x| format!("{x:.1}"));
    let signed = |x: Option<f64>| x.map_or_else(|| "-".into(), |x| format!("{:+.0} %", 100.0 * x));
    let _ = writeln!(
        md,
        "- **PPO takes more decision steps per completed join than DQN and DDQN (about +10 %)** \
         (paper). Ours, mean over seeds x pairs of the mean per completed join, with its 95 % \
         interval: PPO {}, {dqn} {}, {ddqn} {} (PPO {} and {}). **{v}**.",
        num_ci(ps.0, ps.1),
        num_ci(qs.0, qs.1),
        num_ci(ds.0, ds.1),
        signed(r1),
        signed(r2)
    );
    let (pd, qd, dd) = (
        per_success(&ppo, distance),
        per_success(&dqn, distance),
        per_success(&ddqn, distance),
    );
    let diff = |a: Option<f64>, b: Option<f64>| a.zip(b).map(|(a, b)| a - b);
    let (d1, d2) = (diff(pd.0, qd.0), diff(pd.0, dd.0));
    let v = verdict(data, &[&ppo, &dqn, &ddqn], UNSHIELDED, || {
        directional(&[side(pd.1, qd.1), side(pd.1, dd.1)], Side::Above)
    });
    let _ = writeln!(
        md,
        "- **PPO joins farther behind its target (+0.9 to 1.2 m), all within 10-20 m** \
         (paper). Ours, mean join distance over seeds x pairs, with its 95 % interval: PPO {} \
         m, {dqn} {} m, {ddqn} {} m (PPO {} and {} m). **{v}**.\n",
        num_ci(pd.0, pd.1),
        num_ci(qd.0, qd.1),
        num_ci(dd.0, dd.1),
        fmt(d1),
        fmt(d2)
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn intervals_decide_by_where_they_lie() {
        assert_eq!(side(Some((0.6, 0.7)), Some((0.4, 0.5))), Side::Above);
        assert_eq!(side(Some((0.4, 0.5)), Some((0.6, 0.7))), Side::Below);
        assert_eq!(side(Some((0.4, 0.6)), Some((0.5, 0.7))), Side::Overlap);
        // Touching is overlapping; no interval decides nothing.
        assert_eq!(side(Some((0.5, 0.6)), Some((0.4, 0.5))), Side::Overlap);
        assert_eq!(side(None, Some((0.4, 0.5))), Side::Overlap);

        use Side::{Above, Below, Overlap};
        assert_eq!(directional(&[Above, Above], Above), "reproduced");
        assert_eq!(directional(&[Below, Below], Above), "reversed");
        assert_eq!(directional(&[Below], Below), "reproduced");
        assert_eq!(directional(&[Above], Below), "reversed");
        assert_eq!(
            directional(&[Overlap, Overlap], Above),
            "not reproduced (the intervals overlap)"
        );
        assert_eq!(
            directional(&[Above, Overlap, Below], Above),
            "partly reproduced (1 of 3 as the paper says, 1 the other way)"
        );
        assert_eq!(directional(&[], Above), "not reproduced (no data)");
    }
}
