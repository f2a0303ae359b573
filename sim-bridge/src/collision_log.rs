//! SUMO's own record of the collisions (`--collision-output`): the independent count that
//! the world's and the environment's counters are checked against.
//!
//! Every world starts SUMO with `--collision-output` into its scenario folder
//! ([`COLLISION_OUTPUT_FILE`]); SUMO completes the file when it closes, so it is read
//! after a polite close ([`crate::world::World::close_reading_records`]). One
//! `<collision>` element per collision, with its time, lane, position, the two vehicles and
//! their speeds; a file that is not well-formed or lacks one of those attributes is an
//! error naming the attribute.

use std::path::Path;

use crate::sumo_output::{self, number, Output, OutputError, ParseError};

/// The name of SUMO's collision output in a scenario's folder.
pub const COLLISION_OUTPUT_FILE: &str = "collisions.xml";

/// One collision as SUMO wrote it.
#[derive(Debug, Clone, PartialEq)]
pub struct LoggedCollision {
    /// Simulation time, s.
    pub time_s: f64,
    /// The vehicle that ran into the other.
    pub collider: String,
    /// The other vehicle.
    pub victim: String,
    /// The collider's speed, m/s.
    pub collider_speed: f64,
    /// The victim's speed, m/s.
    pub victim_speed: f64,
    /// The lane's id.
    pub lane: String,
    /// Position on the lane, m.
    pub pos: f64,
}

impl LoggedCollision {
    /// Whether `id` is one of the two vehicles.
    pub fn involves(&self, id: &str) -> bool {
        self.collider == id || self.victim == id
    }
}

/// Reads the collisions of a collision output file.
pub fn read(path: &Path) -> Result<Vec<LoggedCollision>, OutputError> {
    sumo_output::read(path, OUTPUT, parse)
}

const OUTPUT: Output = Output {
    name: "collision output",
    element: "collision",
};

fn parse(text: &str) -> Result<Vec<LoggedCollision>, ParseError> {
    let doc = roxmltree::Document::parse(text).map_err(ParseError::Xml)?;
    doc.descendants()
        .filter(|n| n.has_tag_name("collision"))
        .enumerate()
        .map(|(index, n)| {
            let text = |attribute: &'static str| {
                n.attribute(attribute)
                    .ok_or(ParseError::Attribute { index, attribute })
            };
            let number = |attribute: &'static str| {
                number(text(attribute)?).ok_or(ParseError::Attribute { index, attribute })
            };
            Ok(LoggedCollision {
                time_s: number("time")?,
                collider: text("collider")?.to_owned(),
                victim: text("victim")?.to_owned(),
                collider_speed: number("colliderSpeed")?,
                victim_speed: number("victimSpeed")?,
                lane: text("lane")?.to_owned(),
                pos: number("pos")?,
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    const TWO: &str = r#"<?xml version="1.0" encoding="UTF-8"?>
<collisions xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance">
    <collision time="312.40" type="collision" lane="e_1" pos="804.31" collider="platoon10.0" victim="cav.20" colliderType="platoon_cav" victimType="mixed_cav" colliderSpeed="22.30" victimSpeed="8.80"/>
    <collision time="400.00" type="collision" lane="e_0" pos="250.00" collider="cav.31" victim="hdv.77" colliderType="mixed_cav" victimType="hdv" colliderSpeed="12.00" victimSpeed="2.00"/>
</collisions>
"#;

    #[test]
    fn collisions_are_read_with_their_vehicles_times_and_places() {
        let Ok(list) = parse(TWO) else {
            panic!("parses")
        };
        assert_eq!(list.len(), 2);
        assert_eq!(list[0].time_s, 312.4);
        assert_eq!(
            (list[0].collider.as_str(), list[0].victim.as_str()),
            ("platoon10.0", "cav.20")
        );
        assert_eq!((list[0].collider_speed, list[0].victim_speed), (22.3, 8.8));
        assert_eq!((list[1].lane.as_str(), list[1].pos), ("e_0", 250.0));
        assert!(list[1].involves("hdv.77") && list[1].involves("cav.31"));
        assert!(!list[1].involves("cav.20"));
        assert!(parse("<collisions/>").is_ok_and(|l| l.is_empty()));
    }

    #[test]
    fn a_broken_file_names_what_is_wrong() {
        assert!(matches!(parse("<collisions>"), Err(ParseError::Xml(_))));
        let no_pos = TWO.replace(r#"pos="250.00""#, "");
        assert!(matches!(
            parse(&no_pos),
            Err(ParseError::Attribute {
                index: 1,
                attribute: "pos"
            })
        ));
        let bad_time = TWO.replace(r#"time="312.40""#, r#"time="soon""#);
        assert!(matches!(
            parse(&bad_time),
            Err(ParseError::Attribute {
                index: 0,
                attribute: "time"
            })
        ));
        let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
        let missing = dir.path().join("none.xml");
        let e = read(&missing)
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(e.contains("none.xml"), "{e}");
    }
}
