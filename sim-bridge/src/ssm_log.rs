//! SUMO's surrogate safety measures (the SSM device, `--device.ssm.*`): near misses by
//! SUMO's own reckoning, the check on the shield's and the judge's TTC beside the
//! collision output ([`crate::collision_log`]).
//!
//! A world started with [`crate::world::WorldConfig::ssm`] equips every vehicle with the
//! device ([`sumo_args`]): time-to-collision and the deceleration rate to avoid a crash
//! against every vehicle within [`RANGE_M`], an encounter kept when its TTC came below
//! [`TTC_THRESHOLD_S`] or its DRAC above [`DRAC_THRESHOLD_MPS2`] (SSM's own defaults).
//! SUMO completes the file when it closes. One `<conflict>` element per encounter and
//! device: `ego` is the vehicle whose device wrote it (every vehicle carrying one, each
//! pair appears twice), `begin` and `end` span the whole encounter (from coming into
//! range until leaving it), and, when the measure was defined, its worst moment:
//! `<minTTC time value>` and `<maxDRAC time value>`. A file that is not well-formed, or a
//! conflict without its vehicles or times, is an error naming it.

use std::ffi::OsString;
use std::path::Path;

use crate::sumo_output::{self, number, Output, OutputError, ParseError};

/// The name of SUMO's SSM output in a scenario's folder.
pub const SSM_OUTPUT_FILE: &str = "ssm.xml";

/// SSM's default TTC threshold, s: a conflict while TTC is below it.
pub const TTC_THRESHOLD_S: f64 = 3.0;
/// SSM's default DRAC threshold, m/s²: a conflict while DRAC is above it.
pub const DRAC_THRESHOLD_MPS2: f64 = 3.0;
/// How far the device looks for the other vehicle, m (SSM's default).
pub const RANGE_M: f64 = 50.0;

/// The SUMO options that equip every vehicle with the device, writing to `file`.
pub fn sumo_args(file: &Path) -> Vec<OsString> {
    let thresholds = format!("{TTC_THRESHOLD_S} {DRAC_THRESHOLD_MPS2}");
    [
        "--device.ssm.probability",
        "1",
        "--device.ssm.deterministic",
        "true",
        "--device.ssm.measures",
        "TTC DRAC",
        "--device.ssm.thresholds",
        thresholds.as_str(),
        "--device.ssm.range",
        &RANGE_M.to_string(),
        "--device.ssm.trajectories",
        "false",
        "--device.ssm.file",
    ]
    .into_iter()
    .map(OsString::from)
    .chain(std::iter::once(file.as_os_str().to_owned()))
    .collect()
}

/// One conflict as SUMO's SSM device wrote it.
#[derive(Debug, Clone, PartialEq)]
pub struct SsmConflict {
    /// Simulation time it began, s.
    pub begin_s: f64,
    /// Simulation time it ended, s.
    pub end_s: f64,
    /// The vehicle whose device wrote the record.
    pub ego: String,
    /// The other vehicle.
    pub foe: String,
    /// The smallest TTC over the conflict, s, and when; `None` when never defined.
    pub min_ttc: Option<(f64, f64)>,
    /// The largest DRAC over the conflict, m/s², and when; `None` when never defined.
    pub max_drac: Option<(f64, f64)>,
}

impl SsmConflict {
    /// Whether `id` is one of the two vehicles.
    pub fn involves(&self, id: &str) -> bool {
        self.ego == id || self.foe == id
    }

    /// Whether the conflict overlaps the time span `[from, to]`, s.
    pub fn overlaps(&self, from: f64, to: f64) -> bool {
        self.begin_s <= to && self.end_s >= from
    }
}

/// Reads the conflicts of an SSM output file.
pub fn read(path: &Path) -> Result<Vec<SsmConflict>, OutputError> {
    sumo_output::read(path, OUTPUT, parse)
}

const OUTPUT: Output = Output {
    name: "SSM output",
    element: "conflict",
};

fn parse(text: &str) -> Result<Vec<SsmConflict>, ParseError> {
    let doc = roxmltree::Document::parse(text).map_err(ParseError::Xml)?;
    doc.descendants()
        .filter(|n| n.has_tag_name("conflict"))
        .enumerate()
        .map(|(index, n)| {
            let text = |attribute: &'static str| {
                n.attribute(attribute)
                    .ok_or(ParseError::Attribute { index, attribute })
            };
            let time = |attribute: &'static str| {
                number(text(attribute)?).ok_or(ParseError::Attribute { index, attribute })
            };
            // An extreme is defined when its element has both a time and a value.
            let extreme = |tag: &str| {
                n.children().find(|c| c.has_tag_name(tag)).and_then(|c| {
                    Some((
                        number(c.attribute("time")?)?,
                        number(c.attribute("value")?)?,
                    ))
                })
            };
            Ok(SsmConflict {
                begin_s: time("begin")?,
                end_s: time("end")?,
                ego: text("ego")?.to_owned(),
                foe: text("foe")?.to_owned(),
                min_ttc: extreme("minTTC"),
                max_drac: extreme("maxDRAC"),
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    const TWO: &str = r#"<?xml version="1.0" encoding="UTF-8"?>
<SSMLog xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance">
    <conflict begin="312.40" end="318.10" ego="cav.20" foe="hdv.7">
        <minTTC time="315.00" position="1000.00,-4.80" type="2" value="1.24" speed="3.10"/>
        <maxDRAC time="315.20" position="1000.00,-4.80" type="2" value="3.87" speed="3.00"/>
        <PET time="NA" position="NA" type="NA" value="NA" speed="NA"/>
    </conflict>
    <conflict begin="400.00" end="401.00" ego="hdv.9" foe="cav.31">
        <minTTC time="NA" position="NA" type="NA" value="NA" speed="NA"/>
        <maxDRAC time="400.50" position="2500.00,-1.60" type="2" value="3.20" speed="0.80"/>
    </conflict>
</SSMLog>
"#;

    #[test]
    fn conflicts_are_read_with_their_vehicles_times_and_extremes() {
        let Ok(list) = parse(TWO) else {
            panic!("parses")
        };
        assert_eq!(list.len(), 2);
        assert_eq!((list[0].begin_s, list[0].end_s), (312.4, 318.1));
        assert_eq!(
            (list[0].ego.as_str(), list[0].foe.as_str()),
            ("cav.20", "hdv.7")
        );
        assert_eq!(list[0].min_ttc, Some((315.0, 1.24)));
        assert_eq!(list[0].max_drac, Some((315.2, 3.87)));
        // `NA` is no value.
        assert_eq!(list[1].min_ttc, None);
        assert_eq!(list[1].max_drac, Some((400.5, 3.2)));
        assert!(list[1].involves("cav.31") && list[1].involves("hdv.9"));
        assert!(!list[1].involves("cav.20"));
        assert!(list[0].overlaps(318.1, 320.0) && list[0].overlaps(300.0, 312.4));
        assert!(!list[0].overlaps(318.2, 320.0) && !list[0].overlaps(300.0, 312.3));
        assert!(parse("<SSMLog/>").is_ok_and(|l| l.is_empty()));
    }

    #[test]
    fn a_broken_file_names_what_is_wrong() {
        assert!(matches!(parse("<SSMLog>"), Err(ParseError::Xml(_))));
        let no_foe = TWO.replace(r#"foe="cav.31""#, "");
        assert!(matches!(
            parse(&no_foe),
            Err(ParseError::Attribute {
                index: 1,
                attribute: "foe"
            })
        ));
        let bad_begin = TWO.replace(r#"begin="312.40""#, r#"begin="NA""#);
        assert!(matches!(
            parse(&bad_begin),
            Err(ParseError::Attribute {
                index: 0,
                attribute: "begin"
            })
        ));
        let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
        let e = read(&dir.path().join("none.xml"))
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(e.contains("none.xml"), "{e}");
    }

    #[test]
    fn the_device_options_name_the_thresholds_and_the_file() {
        let args = sumo_args(Path::new("/tmp/s.xml"));
        let text: Vec<String> = args
            .iter()
            .map(|a| a.to_string_lossy().into_owned())
            .collect();
        let value = |key: &str| {
            let i = text
                .iter()
                .position(|a| a == key)
                .unwrap_or_else(|| panic!("{key}"));
            text[i + 1].clone()
        };
        assert_eq!(value("--device.ssm.probability"), "1");
        assert_eq!(value("--device.ssm.thresholds"), "3 3");
        assert_eq!(value("--device.ssm.measures"), "TTC DRAC");
        assert_eq!(value("--device.ssm.file"), "/tmp/s.xml");
    }
}
