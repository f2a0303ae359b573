//! The flash blob: its byte layout rebuilt independently, one test per error, its size
//! bound, and property tests (round trip; no input panics).

// A failing test panics; that is its job.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::indexing_slicing,
    clippy::panic
)]

use controller::blob::{
    self, BlobError, LayerSizes, ModelInfo, ModelKind, ModelName, SourceRevision, TrainingMetadata,
    FORMAT_VERSION, HEADER_LEN, MAX_BLOB_LEN,
};
use controller::mlp::{Mlp, Normalisation, LAYER_SIZES, PARAMETER_COUNT};
use controller::policy::Policy;
use controller::{Observation, OBSERVATION_LEN};
use crc::{Crc, CRC_32_ISO_HDLC};
use proptest::prelude::*;

const CRC32: Crc<u32> = Crc::<u32>::new(&CRC_32_ISO_HDLC);

fn info(kind: ModelKind, name: &str, steps: u64, revision: &str) -> ModelInfo {
    ModelInfo {
        kind,
        name: ModelName::try_from(name).unwrap(),
        training: TrainingMetadata {
            decision_steps: steps,
            source_revision: SourceRevision::try_from(revision).unwrap(),
        },
    }
}

fn sample_info() -> ModelInfo {
    info(
        ModelKind::PpoActor,
        "ppo-shield-500-2000",
        1_000_000,
        "fabe79a",
    )
}

fn sample_normalisation() -> Normalisation {
    let mut mean = [0.0; OBSERVATION_LEN];
    let mut std = [1.0; OBSERVATION_LEN];
    for (i, (m, s)) in mean.iter_mut().zip(std.iter_mut()).enumerate() {
        *m = i as f32 * 3.0;
        *s = 1.0 + i as f32;
    }
    Normalisation::new(mean, std).unwrap()
}

fn to_bytes(mlp: &Mlp, info: &ModelInfo) -> Vec<u8> {
    let mut buf = vec![0u8; MAX_BLOB_LEN];
    let n = blob::write(mlp, info, &mut buf).unwrap();
    buf.truncate(n);
    buf
}

/// All parameters in PyTorch order: per layer `weight[out][in]` row-major, then `bias`.
fn parameters(mlp: &Mlp) -> Vec<f32> {
    let mut out = Vec::with_capacity(PARAMETER_COUNT);
    for layer in 0..5 {
        let (fan_in, fan_out) = (LAYER_SIZES[layer], LAYER_SIZES[layer + 1]);
        for row in 0..fan_out {
            for col in 0..fan_in {
                out.push(mlp.weight(layer, row, col).unwrap());
            }
        }
        for row in 0..fan_out {
            out.push(mlp.bias(layer, row).unwrap());
        }
    }
    out
}

/// A payload built by hand from the documented field order (postcard only for the
/// string/varint fields).
fn payload(
    name: &str,
    training: &TrainingMetadata,
    sizes: &[u16],
    norm: Option<([f32; 15], [f32; 15])>,
    params: &[f32],
) -> Vec<u8> {
    let mut p = postcard::to_extend(name, Vec::new()).unwrap();
    p = postcard::to_extend(training, p).unwrap();
    p = postcard::to_extend(sizes, p).unwrap();
    match norm {
        None => p.push(0),
        Some((mean, std)) => {
            p.push(1);
            for v in mean.iter().chain(std.iter()) {
                p.extend_from_slice(&v.to_le_bytes());
            }
        }
    }
    for v in params {
        p.extend_from_slice(&v.to_le_bytes());
    }
    p
}

/// Header + payload + CRC, built by hand.
fn frame(version: u16, kind: u16, payload: &[u8]) -> Vec<u8> {
    let mut b = Vec::new();
    b.extend_from_slice(b"PJMB");
    b.extend_from_slice(&version.to_le_bytes());
    b.extend_from_slice(&kind.to_le_bytes());
    b.extend_from_slice(&(payload.len() as u32).to_le_bytes());
    b.extend_from_slice(payload);
    let crc = CRC32.checksum(&b);
    b.extend_from_slice(&crc.to_le_bytes());
    b
}

fn load_err(bytes: &[u8]) -> BlobError {
    let mut target = Mlp::seeded(1);
    blob::load_into(bytes, &mut target).unwrap_err()
}

fn sizes(s: &[u16]) -> LayerSizes {
    LayerSizes::from_slice(s).unwrap()
}

fn valid_sizes() -> Vec<u16> {
    LAYER_SIZES.iter().map(|&s| s as u16).collect()
}

#[test]
fn writer_matches_the_documented_layout_byte_for_byte() {
    let mlp = Mlp::seeded(5).with_normalisation(Some(sample_normalisation()));
    let info = sample_info();
    let n = sample_normalisation();
    let by_hand = frame(
        1,
        2,
        &payload(
            "ppo-shield-500-2000",
            &info.training,
            &valid_sizes(),
            Some((*n.mean(), *n.std())),
            &parameters(&mlp),
        ),
    );
    assert_eq!(to_bytes(&mlp, &info), by_hand);
    // The `Vec` writer (feature `alloc`, on for the tests through `std`) writes the same.
    #[cfg(feature = "alloc")]
    assert_eq!(blob::to_vec(&mlp, &info).unwrap(), by_hand);
}

#[test]
fn round_trip_restores_network_and_info() {
    let mlp = Mlp::seeded(11).with_normalisation(Some(sample_normalisation()));
    let bytes = to_bytes(&mlp, &sample_info());
    let (loaded, info) = blob::load(&bytes).unwrap();
    assert_eq!(loaded, mlp);
    assert_eq!(info, sample_info());
    let x = [3.0; OBSERVATION_LEN];
    assert_eq!(loaded.forward(&x), mlp.forward(&x));
    // The header accounts for every byte: header, payload, CRC.
    let header = blob::verify(&bytes).unwrap();
    assert_eq!(header.blob_len(), bytes.len());
    assert_eq!(header.payload_len, bytes.len() - 12 - 4);
}

#[test]
fn blob_stays_under_37_kb() {
    // Largest possible blob: full-length name and revision, u64::MAX steps, normalisation.
    let mlp = Mlp::seeded(2).with_normalisation(Some(sample_normalisation()));
    let longest = info(
        ModelKind::Dqn,
        &"n".repeat(32),
        u64::MAX,
        "0123456789abcdef0123456789abcdef01234567",
    );
    let bytes = to_bytes(&mlp, &longest);
    assert_eq!(bytes.len(), MAX_BLOB_LEN);
    assert_eq!(MAX_BLOB_LEN, 36_476); // the figure in the blob module docs
    assert!(bytes.len() < 37_000, "{} bytes", bytes.len());
    assert_eq!(blob::encoded_len(&mlp, &longest).unwrap(), bytes.len());

    let typical = to_bytes(&Mlp::seeded(2), &sample_info());
    // name 1 + 19, steps 3 + revision 1 + 7, sizes 7, no normalisation 1.
    assert_eq!(
        typical.len(),
        HEADER_LEN + 20 + 11 + 7 + 1 + PARAMETER_COUNT * 4 + 4
    );
    assert_eq!(typical.len(), 36_303);
}

#[test]
fn trailing_bytes_after_the_crc_are_ignored() {
    // A blob read straight from a larger, erased (0xFF) flash partition.
    let mlp = Mlp::seeded(4);
    let mut bytes = to_bytes(&mlp, &sample_info());
    bytes.extend_from_slice(&[0xFF; 1000]);
    assert_eq!(blob::load(&bytes).unwrap().0, mlp);
}

#[test]
fn truncated_at_any_length_is_reported() {
    let bytes = to_bytes(&Mlp::seeded(4), &sample_info());
    let total = bytes.len();
    for len in [0, 1, 3, 4, 5, 6, 7, 8, 11] {
        assert_eq!(
            load_err(&bytes[..len]),
            BlobError::Truncated {
                needed: HEADER_LEN,
                available: len
            },
            "length {len}"
        );
    }
    for len in [12, 13, 100, 20_000, total - 4, total - 1] {
        assert_eq!(
            load_err(&bytes[..len]),
            BlobError::Truncated {
                needed: total,
                available: len
            },
            "length {len}"
        );
    }
}

#[test]
fn flipped_bytes_fail_the_crc() {
    let bytes = to_bytes(&Mlp::seeded(4), &sample_info());
    let total = bytes.len();
    // Every position after the length field: payload and CRC trailer.
    for at in (HEADER_LEN..total).step_by(97).chain([total - 1]) {
        let mut bad = bytes.clone();
        bad[at] ^= 0x10;
        assert!(
            matches!(load_err(&bad), BlobError::CrcMismatch { .. }),
            "byte {at}"
        );
    }
    // The model-kind field is covered too.
    let mut bad = bytes.clone();
    bad[6] ^= 0x01;
    let stored = u32::from_le_bytes(bytes[total - 4..].try_into().unwrap());
    assert_eq!(
        load_err(&bad),
        BlobError::CrcMismatch {
            stored,
            computed: CRC32.checksum(&bad[..total - 4])
        }
    );
}

#[test]
fn wrong_magic_is_reported() {
    let mut bytes = to_bytes(&Mlp::seeded(4), &sample_info());
    bytes[..4].copy_from_slice(b"PJMX");
    assert_eq!(load_err(&bytes), BlobError::BadMagic(*b"PJMX"));
    assert_eq!(
        load_err(b"\x7fELF and then some"),
        BlobError::BadMagic(*b"\x7fELF")
    );
}

#[test]
fn newer_and_zero_versions_are_unsupported() {
    let mut bytes = to_bytes(&Mlp::seeded(4), &sample_info());
    for version in [FORMAT_VERSION + 1, 0, u16::MAX] {
        bytes[4..6].copy_from_slice(&version.to_le_bytes());
        assert_eq!(
            load_err(&bytes),
            BlobError::UnsupportedVersion {
                found: version,
                supported: 1
            }
        );
    }
}

#[test]
fn unknown_model_kind_is_reported() {
    let p = payload(
        "x",
        &TrainingMetadata::default(),
        &valid_sizes(),
        None,
        &parameters(&Mlp::seeded(1)),
    );
    assert_eq!(load_err(&frame(1, 3, &p)), BlobError::UnknownModelKind(3));
    assert!(blob::load(&frame(1, 2, &p)).is_ok());
}

#[test]
fn wrong_layer_sizes_are_reported() {
    let params = parameters(&Mlp::seeded(1));
    for wrong in [
        vec![15, 32, 64, 64, 32, 7],
        vec![15, 32, 64, 32, 6],
        vec![16, 32, 64, 64, 32, 6],
        vec![],
    ] {
        let p = payload("x", &TrainingMetadata::default(), &wrong, None, &params);
        assert_eq!(
            load_err(&frame(1, 0, &p)),
            BlobError::WrongLayerSizes(sizes(&wrong))
        );
    }
    // More sizes than a blob may list: malformed.
    let p = payload("x", &TrainingMetadata::default(), &[8; 17], None, &params);
    assert!(matches!(
        load_err(&frame(1, 0, &p)),
        BlobError::Malformed(_)
    ));
}

#[test]
fn nan_and_infinite_weights_are_reported() {
    let good = parameters(&Mlp::seeded(1));
    // Offsets of the layers in the flat parameter list.
    let layer_start = |layer: usize| -> usize {
        (0..layer)
            .map(|l| (LAYER_SIZES[l] + 1) * LAYER_SIZES[l + 1])
            .sum()
    };
    for (layer, index, value) in [
        (0, 0, f32::NAN),
        (2, 100, f32::INFINITY),
        (3, 64 * 32 + 5, f32::NEG_INFINITY), // bias 5 of layer 3
        (4, 32 * 6 + 5, f32::NAN),           // the very last parameter
    ] {
        let mut params = good.clone();
        params[layer_start(layer) + index] = value;
        let p = payload(
            "x",
            &TrainingMetadata::default(),
            &valid_sizes(),
            None,
            &params,
        );
        assert_eq!(
            load_err(&frame(1, 0, &p)),
            BlobError::NonFiniteWeight { layer, index }
        );
    }
}

#[test]
fn writer_refuses_non_finite_weights() {
    let mlp = Mlp::from_fn(
        |l, r, c| {
            if (l, r, c) == (1, 2, 3) {
                f32::NAN
            } else {
                0.5
            }
        },
        |_, _| 0.0,
    );
    let mut buf = vec![0u8; MAX_BLOB_LEN];
    assert_eq!(
        blob::write(&mlp, &sample_info(), &mut buf),
        Err(BlobError::NonFiniteWeight {
            layer: 1,
            index: 2 * 32 + 3
        })
    );
}

#[test]
fn bad_normalisation_is_reported() {
    let params = parameters(&Mlp::seeded(1));
    let mean = [0.0f32; 15];
    let std = [1.0f32; 15];
    let cases: [(usize, f32, f32); 5] = [
        (4, 0.0, 0.0),
        (0, 0.0, -1.0),
        (14, f32::NAN, 1.0),
        (7, 0.0, f32::INFINITY),
        (9, 0.0, f32::NAN),
    ];
    for (feature, m, s) in cases {
        let (mut mean, mut std) = (mean, std);
        mean[feature] = m;
        std[feature] = s;
        let p = payload(
            "x",
            &TrainingMetadata::default(),
            &valid_sizes(),
            Some((mean, std)),
            &params,
        );
        assert_eq!(
            load_err(&frame(1, 0, &p)),
            BlobError::BadNormalisation { feature }
        );
    }
}

#[test]
fn malformed_payloads_are_reported() {
    let params = parameters(&Mlp::seeded(1));
    let meta = TrainingMetadata::default();
    // Invalid UTF-8 in the name.
    let mut p = payload("ab", &meta, &valid_sizes(), None, &params);
    p[1] = 0xFF;
    assert_eq!(
        load_err(&frame(1, 0, &p)),
        BlobError::Malformed(postcard::Error::DeserializeBadUtf8)
    );
    // A name over 32 bytes.
    let p = payload(&"n".repeat(33), &meta, &valid_sizes(), None, &params);
    assert!(matches!(
        load_err(&frame(1, 0, &p)),
        BlobError::Malformed(_)
    ));
    // A bad option tag for the normalisation.
    let mut p = payload("", &meta, &valid_sizes(), None, &params);
    let tag_at = 1 + 2 + 7;
    assert_eq!(p[tag_at], 0);
    p[tag_at] = 2;
    assert_eq!(
        load_err(&frame(1, 0, &p)),
        BlobError::Malformed(postcard::Error::DeserializeBadOption)
    );
    // One parameter short (a consistent header and CRC around it).
    let p = payload("", &meta, &valid_sizes(), None, &params[1..]);
    assert_eq!(
        load_err(&frame(1, 0, &p)),
        BlobError::Malformed(postcard::Error::DeserializeUnexpectedEnd)
    );
    // Extra bytes inside the payload.
    let mut p = payload("", &meta, &valid_sizes(), None, &params);
    p.extend_from_slice(&[0, 0, 0]);
    assert_eq!(
        load_err(&frame(1, 0, &p)),
        BlobError::TrailingPayload { unused: 3 }
    );
}

#[test]
fn small_output_buffer_is_reported_and_left_alone() {
    let mlp = Mlp::seeded(4);
    let needed = blob::encoded_len(&mlp, &sample_info()).unwrap();
    let mut buf = vec![0xAAu8; needed - 1];
    assert_eq!(
        blob::write(&mlp, &sample_info(), &mut buf),
        Err(BlobError::BufferTooSmall {
            needed,
            available: needed - 1
        })
    );
    assert!(buf.iter().all(|&b| b == 0xAA));
}

#[test]
fn errors_display_what_went_wrong() {
    let cases: [(BlobError, &str); 6] = [
        (
            BlobError::Truncated {
                needed: 12,
                available: 3,
            },
            "needs 12 bytes, got 3",
        ),
        (BlobError::BadMagic(*b"ABCD"), "magic"),
        (
            BlobError::UnsupportedVersion {
                found: 2,
                supported: 1,
            },
            "version 2",
        ),
        (
            BlobError::CrcMismatch {
                stored: 1,
                computed: 2,
            },
            "CRC mismatch: stored 0x00000001, computed 0x00000002",
        ),
        (
            BlobError::WrongLayerSizes(sizes(&[15, 6])),
            "[15, 6] do not match this build's [15, 32, 64, 64, 32, 6]",
        ),
        (
            BlobError::NonFiniteWeight { layer: 2, index: 7 },
            "weight 7 of layer 2",
        ),
    ];
    for (e, text) in cases {
        let shown = e.to_string();
        assert!(shown.contains(text), "{shown:?} lacks {text:?}");
    }
}

fn arbitrary_mlp() -> impl Strategy<Value = Mlp> {
    // Raw f32 bit patterns from a seed, with the all-ones exponent (NaN/inf) cleared, so
    // weights span every finite magnitude, sign and subnormals.
    (any::<u64>(), any::<bool>(), any::<u64>()).prop_map(|(seed, normalise, norm_seed)| {
        let bits = |a: usize, b: usize, c: usize| -> f32 {
            let mut h = seed ^ ((a as u64) << 40) ^ ((b as u64) << 20) ^ c as u64;
            h = h.wrapping_mul(0x9E37_79B9_7F4A_7C15);
            h ^= h >> 29;
            let raw = (h >> 16) as u32;
            let raw = if (raw >> 23) & 0xFF == 0xFF {
                raw & !(1 << 30)
            } else {
                raw
            };
            f32::from_bits(raw)
        };
        let mlp = Mlp::from_fn(bits, |l, r| bits(l + 7, r, 999));
        let norm = normalise.then(|| {
            let mut mean = [0.0; 15];
            let mut std = [0.0; 15];
            for i in 0..15 {
                mean[i] = (norm_seed.rotate_left(i as u32) % 1000) as f32 - 500.0;
                std[i] = 0.001 + (norm_seed.rotate_right(i as u32) % 997) as f32;
            }
            Normalisation::new(mean, std).unwrap()
        });
        mlp.with_normalisation(norm)
    })
}

fn arbitrary_info() -> impl Strategy<Value = ModelInfo> {
    (0u16..3, "\\PC{0,8}", any::<u64>(), "[0-9a-f]{0,40}").prop_map(|(kind, name, steps, rev)| {
        info(ModelKind::from_code(kind).unwrap(), &name, steps, &rev)
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn write_then_load_round_trips(mlp in arbitrary_mlp(), info in arbitrary_info()) {
        let bytes = to_bytes(&mlp, &info);
        prop_assert!(bytes.len() <= MAX_BLOB_LEN);
        let mut target = Mlp::zeroed();
        let loaded = blob::load_into(&bytes, &mut target).unwrap();
        prop_assert_eq!(loaded, info);
        prop_assert_eq!(parameters(&target).iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                        parameters(&mlp).iter().map(|v| v.to_bits()).collect::<Vec<_>>());
        prop_assert_eq!(target.normalisation(), mlp.normalisation());
    }

    #[test]
    fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..4096)) {
        let mut target = Mlp::seeded(3);
        let result = blob::load_into(&bytes, &mut target);
        prop_assert!(result.is_err());
        prop_assert_eq!(target, Mlp::zeroed());
    }

    #[test]
    fn arbitrary_bytes_behind_a_valid_header_never_panic(
        body in proptest::collection::vec(any::<u8>(), 0..1024),
        kind in 0u16..4,
    ) {
        // A correct header and CRC, so the payload decoder itself sees the junk.
        let bytes = frame(1, kind, &body);
        let mut target = Mlp::seeded(3);
        prop_assert!(blob::load_into(&bytes, &mut target).is_err());
    }

    #[test]
    fn mutated_valid_blobs_never_panic(
        edits in proptest::collection::vec((0usize..40_000, any::<u8>()), 1..8),
        fix_crc in any::<bool>(),
    ) {
        let original = to_bytes(&Mlp::seeded(8), &sample_info());
        let mut bytes = original.clone();
        let len = bytes.len();
        for (at, value) in edits {
            bytes[at % len] = value;
        }
        if fix_crc {
            let crc = CRC32.checksum(&bytes[..len - 4]);
            bytes[len - 4..].copy_from_slice(&crc.to_le_bytes());
        }
        let mut target = Mlp::seeded(3);
        match blob::load_into(&bytes, &mut target) {
            // A refused blob leaves no half-loaded network behind.
            Err(_) => prop_assert_eq!(target, Mlp::zeroed()),
            // Without a fixed CRC, only an edit that changed nothing can load.
            Ok(_) => prop_assert!(fix_crc || bytes == original),
        }
    }

    #[test]
    fn arbitrary_observations_never_panic(
        x in proptest::array::uniform15(proptest::num::f32::ANY),
        seed in any::<u64>(),
    ) {
        let mlp = Mlp::seeded(seed).with_normalisation(Some(sample_normalisation()));
        let decision = mlp.decide(&Observation(x));
        // The action is the first largest output (NaN outputs never win).
        let best = decision
            .outputs
            .iter()
            .enumerate()
            .fold(None::<(usize, f32)>, |best, (i, &v)| match best {
                _ if v.is_nan() => best,
                Some((_, b)) if v <= b => best,
                _ => Some((i, v)),
            })
            .map_or(0, |(i, _)| i);
        prop_assert_eq!(decision.action.index(), best);
        if x.iter().all(|v| v.abs() < 1.0e6) {
            prop_assert!(decision.outputs.iter().all(|v| v.is_finite()));
        }
    }
}
