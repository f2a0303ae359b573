//! The road network: netconvert run once per distinct road in a process, its output
//! copied for later scenarios with the same road.

use std::path::{Path, PathBuf};
use std::sync::Mutex;

use super::*;

/// Networks built so far in this process, by netconvert binary and input files: the road
/// is the same for every episode while the flows change, and a netconvert run costs a
/// good part of an episode's work.
static NETWORKS: Mutex<Vec<(NetworkKey, String)>> = Mutex::new(Vec::new());
/// Enough for every road a run uses; the oldest is forgotten first.
const NETWORKS_KEPT: usize = 8;

#[derive(PartialEq, Eq)]
struct NetworkKey {
    netconvert: PathBuf,
    nodes: String,
    edges: String,
}

/// Writes the network file into `dir`: from the cache when netconvert already converted
/// these inputs in this process, otherwise by running it (and caching its output).
pub(super) fn write_network(
    netconvert: &Path,
    dir: &Path,
    nodes: &str,
    edges: &str,
) -> Result<(), ScenarioError> {
    let key = NetworkKey {
        netconvert: netconvert.to_path_buf(),
        nodes: nodes.to_owned(),
        edges: edges.to_owned(),
    };
    let net_path = dir.join(NET_FILE);
    let cached = NETWORKS
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .iter()
        .find(|(k, _)| *k == key)
        .map(|(_, net)| net.clone());
    if let Some(net) = cached {
        return write_file(&net_path, &net);
    }
    run_netconvert(netconvert, dir)?;
    let net = std::fs::read_to_string(&net_path).map_err(|source| ScenarioError::Io {
        path: net_path.clone(),
        source,
    })?;
    let mut networks = NETWORKS.lock().unwrap_or_else(|e| e.into_inner());
    if !networks.iter().any(|(k, _)| *k == key) {
        if networks.len() >= NETWORKS_KEPT {
            networks.remove(0);
        }
        networks.push((key, net));
    }
    Ok(())
}

pub(super) fn run_netconvert(netconvert: &Path, dir: &Path) -> Result<(), ScenarioError> {
    let output = sumo::command(netconvert)
        .current_dir(dir)
        .args(["--node-files", NODES_FILE, "--edge-files", EDGES_FILE])
        .args(["--output-file", NET_FILE, "--no-turnarounds", "true"])
        .output()
        .map_err(|err| ScenarioError::Netconvert {
            status: format!("cannot run {netconvert:?}: {err}"),
            stderr: String::new(),
        })?;
    if output.status.success() {
        Ok(())
    } else {
        Err(ScenarioError::Netconvert {
            status: output.status.to_string(),
            stderr: String::from_utf8_lossy(&output.stderr).into_owned(),
        })
    }
}
