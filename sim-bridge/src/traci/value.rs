//! Typed TraCI values and the few variables whose layout is not a plain typed value.

use super::codec::Reader;
use super::error::{DecodeError, Problem};
use super::ids::{cmd, simulation, ty, vehicle};

/// Deepest nesting of compound values accepted (SUMO itself sends at most 2 levels).
const MAX_DEPTH: usize = 8;

/// A decoded TraCI value.
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    /// Unsigned byte (0x07).
    UByte(u8),
    /// Signed byte (0x08).
    Byte(i8),
    /// int32 (0x09).
    Int(i32),
    /// double (0x0b).
    Double(f64),
    /// string (0x0c).
    String(String),
    /// string list (0x0e).
    StringList(Vec<String>),
    /// double list (0x10).
    DoubleList(Vec<f64>),
    /// x, y (0x01), or longitude, latitude (0x00).
    Position2D {
        /// x (or longitude).
        x: f64,
        /// y (or latitude).
        y: f64,
    },
    /// x, y, z (0x03), or longitude, latitude, altitude (0x02).
    Position3D {
        /// x.
        x: f64,
        /// y.
        y: f64,
        /// z.
        z: f64,
    },
    /// Edge, position and lane (0x04).
    RoadMap {
        /// Edge id.
        edge: String,
        /// Position on the edge in m.
        pos: f64,
        /// Lane index.
        lane: u8,
    },
    /// Polygon (0x06).
    Polygon(Vec<(f64, f64)>),
    /// RGBA colour (0x11).
    Color([u8; 4]),
    /// Compound (0x0f) of typed values, e.g. the leader: `[String(id), Double(gap)]`.
    Compound(Vec<Value>),
    /// Vehicle neighbours (vehicle variable 0xbf): ids and distances.
    Neighbors(Vec<(String, f64)>),
    /// The collisions of the last step (simulation variable 0x23).
    Collisions(Vec<Collision>),
}

/// One collision as SUMO reports it (simulation variable 0x23).
#[derive(Debug, Clone, PartialEq)]
pub struct Collision {
    /// The vehicle that caused it (usually the follower).
    pub collider: String,
    /// The other vehicle.
    pub victim: String,
    /// vType of the collider.
    pub collider_type: String,
    /// vType of the victim.
    pub victim_type: String,
    /// Collider speed in m/s.
    pub collider_speed: f64,
    /// Victim speed in m/s.
    pub victim_speed: f64,
    /// Kind, e.g. "collision", "frontal", "junction".
    pub kind: String,
    /// Lane id.
    pub lane: String,
    /// Position on the lane in m.
    pub pos: f64,
}

impl Value {
    /// The number, for `Double` (and `Int`, widened).
    pub fn as_f64(&self) -> Option<f64> {
        match self {
            Value::Double(v) => Some(*v),
            Value::Int(v) => Some(f64::from(*v)),
            _ => None,
        }
    }

    /// The integer, for `Int`, `UByte` and `Byte`.
    pub fn as_i32(&self) -> Option<i32> {
        match self {
            Value::Int(v) => Some(*v),
            Value::UByte(v) => Some(i32::from(*v)),
            Value::Byte(v) => Some(i32::from(*v)),
            _ => None,
        }
    }

    /// The text, for `String`.
    pub fn as_str(&self) -> Option<&str> {
        match self {
            Value::String(s) => Some(s),
            _ => None,
        }
    }

    /// The strings, for `StringList`.
    pub fn as_string_list(&self) -> Option<&[String]> {
        match self {
            Value::StringList(v) => Some(v),
            _ => None,
        }
    }

    /// x and y, for `Position2D` and `Position3D`.
    pub fn as_position(&self) -> Option<(f64, f64)> {
        match self {
            Value::Position2D { x, y } | Value::Position3D { x, y, .. } => Some((*x, *y)),
            _ => None,
        }
    }

    /// The leader or follower (vehicle variables 0x68, 0x78): `Some((id, gap))`, or `None`
    /// when SUMO reports no vehicle (an empty id).
    pub fn as_leader(&self) -> Option<(&str, f64)> {
        match self {
            Value::Compound(items) => match items.as_slice() {
                [Value::String(id), Value::Double(gap)] if !id.is_empty() => Some((id, *gap)),
                _ => None,
            },
            _ => None,
        }
    }

    /// The collisions, for `Collisions`.
    pub fn as_collisions(&self) -> Option<&[Collision]> {
        match self {
            Value::Collisions(v) => Some(v),
            _ => None,
        }
    }

    /// Decodes one typed value (type tag, then payload).
    pub fn decode(r: &mut Reader<'_>) -> Result<Value, DecodeError> {
        decode_typed(r, 0)
    }

    /// Decodes the value of variable `var` of the domain whose get command is `get_cmd`:
    /// like [`Value::decode`], except for the variables SUMO writes in a layout of their own
    /// (vehicle neighbours, simulation collisions).
    pub fn decode_variable(get_cmd: u8, var: u8, r: &mut Reader<'_>) -> Result<Value, DecodeError> {
        match (get_cmd, var) {
            (cmd::GET_VEHICLE_VARIABLE, vehicle::NEIGHBORS) => decode_neighbors(r),
            (cmd::GET_SIM_VARIABLE, simulation::COLLISIONS) => decode_collisions(r),
            _ => Value::decode(r),
        }
    }
}

fn decode_typed(r: &mut Reader<'_>, depth: usize) -> Result<Value, DecodeError> {
    let tag_at = r.position();
    let tag = r.u8("value type")?;
    decode_payload(r, tag, tag_at, depth)
}

fn decode_payload(
    r: &mut Reader<'_>,
    tag: u8,
    tag_at: usize,
    depth: usize,
) -> Result<Value, DecodeError> {
    Ok(match tag {
        ty::UBYTE => Value::UByte(r.u8("ubyte")?),
        ty::BYTE => Value::Byte(r.i8("byte")?),
        ty::INTEGER => Value::Int(r.i32("int")?),
        ty::DOUBLE => Value::Double(r.f64("double")?),
        ty::STRING => Value::String(r.string("string")?.to_owned()),
        ty::STRING_LIST => {
            let n = r.count(4, "string list count")?;
            let mut items = Vec::with_capacity(n);
            for _ in 0..n {
                items.push(r.string("string list item")?.to_owned());
            }
            Value::StringList(items)
        }
        ty::DOUBLE_LIST => {
            let n = r.count(8, "double list count")?;
            let mut items = Vec::with_capacity(n);
            for _ in 0..n {
                items.push(r.f64("double list item")?);
            }
            Value::DoubleList(items)
        }
        ty::POSITION_2D | ty::POSITION_LON_LAT => Value::Position2D {
            x: r.f64("position x")?,
            y: r.f64("position y")?,
        },
        ty::POSITION_3D | ty::POSITION_LON_LAT_ALT => Value::Position3D {
            x: r.f64("position x")?,
            y: r.f64("position y")?,
            z: r.f64("position z")?,
        },
        ty::POSITION_ROADMAP => Value::RoadMap {
            edge: r.string("road map edge")?.to_owned(),
            pos: r.f64("road map position")?,
            lane: r.u8("road map lane")?,
        },
        ty::POLYGON => {
            let short = r.u8("polygon size")?;
            let n = if short == 0 {
                r.count(16, "polygon size")?
            } else {
                usize::from(short)
            };
            if n.saturating_mul(16) > r.remaining() {
                return Err(r.error("polygon points", Problem::BadLength(n as i64)));
            }
            let mut points = Vec::with_capacity(n);
            for _ in 0..n {
                points.push((r.f64("polygon x")?, r.f64("polygon y")?));
            }
            Value::Polygon(points)
        }
        ty::COLOR => {
            let c = r.take(4, "color")?;
            Value::Color([
                c.first().copied().unwrap_or(0),
                c.get(1).copied().unwrap_or(0),
                c.get(2).copied().unwrap_or(0),
                c.get(3).copied().unwrap_or(0),
            ])
        }
        ty::COMPOUND => {
            if depth >= MAX_DEPTH {
                return Err(r.error("compound", Problem::TooDeep));
            }
            let n = r.count(1, "compound count")?;
            let mut items = Vec::with_capacity(n);
            for _ in 0..n {
                items.push(decode_typed(r, depth + 1)?);
            }
            Value::Compound(items)
        }
        other => {
            return Err(DecodeError {
                what: "value type",
                offset: tag_at,
                problem: Problem::UnknownType(other),
            })
        }
    })
}

/// Vehicle neighbours: compound tag, int32 count, then untyped (id string, distance double).
fn decode_neighbors(r: &mut Reader<'_>) -> Result<Value, DecodeError> {
    r.expect_type(ty::COMPOUND, "neighbors type")?;
    let n = r.count(12, "neighbors count")?;
    let mut items = Vec::with_capacity(n);
    for _ in 0..n {
        let id = r.string("neighbor id")?.to_owned();
        items.push((id, r.f64("neighbor distance")?));
    }
    Ok(Value::Neighbors(items))
}

/// Collisions: compound tag and an item count that SUMO does not keep consistent with the
/// payload (checked: 5 for one collision), then a typed int n and n groups of 9 typed
/// values. Like the reference client, the compound count is read and ignored.
fn decode_collisions(r: &mut Reader<'_>) -> Result<Value, DecodeError> {
    r.expect_type(ty::COMPOUND, "collisions type")?;
    r.i32("collisions compound count")?;
    r.expect_type(ty::INTEGER, "collisions number type")?;
    // Each collision takes at least 9 tags, 6 string lengths and 3 doubles.
    let n = r.count(9 + 6 * 4 + 3 * 8, "collisions number")?;
    let mut items = Vec::with_capacity(n);
    for _ in 0..n {
        items.push(Collision {
            collider: r.typed_string("collider")?.to_owned(),
            victim: r.typed_string("victim")?.to_owned(),
            collider_type: r.typed_string("collider type")?.to_owned(),
            victim_type: r.typed_string("victim type")?.to_owned(),
            collider_speed: r.typed_f64("collider speed")?,
            victim_speed: r.typed_f64("victim speed")?,
            kind: r.typed_string("collision type")?.to_owned(),
            lane: r.typed_string("collision lane")?.to_owned(),
            pos: r.typed_f64("collision position")?,
        });
    }
    Ok(Value::Collisions(items))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn decode(bytes: &[u8]) -> Result<Value, DecodeError> {
        Value::decode(&mut Reader::new(bytes))
    }

    fn polygon(size: &[u8], points: &[(f64, f64)]) -> Vec<u8> {
        let mut bytes = vec![ty::POLYGON];
        bytes.extend_from_slice(size);
        for (x, y) in points {
            bytes.extend_from_slice(&x.to_be_bytes());
            bytes.extend_from_slice(&y.to_be_bytes());
        }
        bytes
    }

    /// A collisions value as SUMO writes it: compound tag, a compound count, a typed count
    /// and, per collision, 6 typed strings and 3 typed doubles (here: empty strings, so each
    /// collision is exactly the smallest one possible).
    fn collisions(count: i32, present: usize) -> Vec<u8> {
        let mut bytes = vec![ty::COMPOUND];
        bytes.extend_from_slice(&5_i32.to_be_bytes());
        bytes.push(ty::INTEGER);
        bytes.extend_from_slice(&count.to_be_bytes());
        let string = |b: &mut Vec<u8>| {
            b.push(ty::STRING);
            b.extend_from_slice(&0_i32.to_be_bytes());
        };
        let double = |b: &mut Vec<u8>, v: f64| {
            b.push(ty::DOUBLE);
            b.extend_from_slice(&v.to_be_bytes());
        };
        for i in 0..present {
            (0..4).for_each(|_| string(&mut bytes));
            double(&mut bytes, 20.0);
            double(&mut bytes, 10.0);
            (0..2).for_each(|_| string(&mut bytes));
            double(&mut bytes, i as f64);
        }
        bytes
    }

    #[test]
    fn numbers_widen_from_every_integer_kind() {
        assert_eq!(Value::Int(-3).as_f64(), Some(-3.0));
        assert_eq!(Value::Double(2.5).as_f64(), Some(2.5));
        assert_eq!(Value::UByte(200).as_i32(), Some(200));
        assert_eq!(Value::Byte(-7).as_i32(), Some(-7));
        assert_eq!(Value::Int(-70_000).as_i32(), Some(-70_000));
        assert_eq!(Value::Double(1.0).as_i32(), None);
        assert_eq!(Value::String("1".into()).as_f64(), None);
    }

    #[test]
    fn texts_and_positions_come_only_from_their_kinds() {
        assert_eq!(Value::String("veh.1".into()).as_str(), Some("veh.1"));
        assert_eq!(Value::Int(1).as_str(), None);
        assert_eq!(
            Value::Position2D { x: 1.5, y: -2.0 }.as_position(),
            Some((1.5, -2.0))
        );
        let p3 = Value::Position3D {
            x: 3.0,
            y: 4.0,
            z: 5.0,
        };
        assert_eq!(p3.as_position(), Some((3.0, 4.0)));
        assert_eq!(Value::Double(1.0).as_position(), None);
    }

    #[test]
    fn an_empty_leader_id_is_no_leader() {
        let leader =
            |id: &str| Value::Compound(vec![Value::String(id.into()), Value::Double(12.5)]);
        assert_eq!(leader("car.3").as_leader(), Some(("car.3", 12.5)));
        assert_eq!(leader("").as_leader(), None);
    }

    #[test]
    fn polygon_sizes_come_as_a_byte_or_as_zero_then_an_int() {
        let points = [(1.0, 2.0), (3.0, -4.0)];
        let short = decode(&polygon(&[2], &points)).unwrap();
        assert_eq!(short, Value::Polygon(points.to_vec()));

        let mut long_size = vec![0];
        long_size.extend_from_slice(&2_i32.to_be_bytes());
        let long = decode(&polygon(&long_size, &points)).unwrap();
        assert_eq!(long, Value::Polygon(points.to_vec()));
    }

    #[test]
    fn a_polygon_larger_than_its_bytes_is_a_bad_length_before_any_point_is_read() {
        let points = [(1.0, 2.0), (3.0, 4.0)];
        // Three points announced, two present: refused at the size, not at a missing point.
        let err = decode(&polygon(&[3], &points)).unwrap_err();
        assert_eq!(err.what, "polygon points");
        assert_eq!(err.problem, Problem::BadLength(3));
        // Exactly as many bytes as the points need is enough.
        assert_eq!(
            decode(&polygon(&[2], &points)).unwrap(),
            Value::Polygon(points.to_vec())
        );
    }

    #[test]
    fn the_smallest_possible_collision_decodes() {
        let bytes = collisions(1, 1);
        let value = Value::decode_variable(
            cmd::GET_SIM_VARIABLE,
            simulation::COLLISIONS,
            &mut Reader::new(&bytes),
        )
        .unwrap();
        let list = value.as_collisions().unwrap();
        assert_eq!(list.len(), 1);
        assert_eq!((list[0].collider_speed, list[0].victim_speed), (20.0, 10.0));
        assert_eq!(list[0].collider, "");
    }

    #[test]
    fn a_collision_count_beyond_the_smallest_collisions_left_is_a_bad_length() {
        // Two collisions announced, one present plus 56 bytes: one byte short of the
        // smallest second collision, so refused at the count.
        let mut bytes = collisions(2, 1);
        bytes.extend_from_slice(&[0; 56]);
        let err = Value::decode_variable(
            cmd::GET_SIM_VARIABLE,
            simulation::COLLISIONS,
            &mut Reader::new(&bytes),
        )
        .unwrap_err();
        assert_eq!(err.what, "collisions number");
        assert_eq!(err.problem, Problem::BadLength(2));
    }
}
