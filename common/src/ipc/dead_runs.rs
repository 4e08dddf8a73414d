//! What the runs whose processes are all gone left in shared memory, whatever their run id: a
//! launcher or a benchmark killed by SIGKILL leaves its own nodes (the recorder's, the
//! benchmark's), and only a run of the same id used to clean them.
//!
//! Every iceoryx2 name of an etic run starts with its domain's prefix ([`run::domain_prefix`],
//! `iox2_etic_ID_`), and iceoryx2 lists and cleans nodes one prefix at a time. So the domains are
//! read off the names in iceoryx2's node and service directories and in /dev/shm, and each gets
//! iceoryx2's own dead-node cleanup under a configuration of its prefix, the caller's otherwise
//! (the root path above all). A node whose process is alive (another run's, another user's) is
//! left alone, as is what a user may not remove. What no node owns any more (a process killed
//! while it shut down, or while its node was made) is removed by name only once no node of the
//! domain, or of a domain within it, may be alive, and nothing of it has changed for
//! [`QUIET_FOR`]: a run being started has files before its first node is listed.
//!
//! [`run::domain_prefix`]: super::run::domain_prefix

use iceoryx2::prelude::*;
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime};

/// How every etic domain's prefix starts (see [`super::run::resource_prefix`]).
pub const ETIC_PREFIX: &str = "iox2_etic_";

/// How long the files of a domain without nodes must have been left unchanged before they are
/// taken for a dead run's: a process being started makes its node within a second.
pub const QUIET_FOR: Duration = Duration::from_secs(10);

/// Where POSIX shared memory lives on Linux, where iceoryx2 puts its segments.
const SHM_DIR: &str = "/dev/shm";

/// What [`sweep_dead_runs`] found and removed.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SweptRuns {
    /// etic domains found in iceoryx2's directories and /dev/shm.
    pub domains: usize,
    /// Dead nodes whose resources iceoryx2 removed.
    pub dead_nodes: u64,
    /// Files no node owned any more, of domains without a node, removed.
    pub orphan_files: u64,
}

/// Cleans what dead processes left in every etic domain under the root path of `config` (its
/// prefix is replaced by each domain's), leaving every live node and what belongs to it.
pub fn sweep_dead_runs(config: &Config) -> SweptRuns {
    let domains = etic_domains(config);
    let mut swept = SweptRuns {
        domains: domains.len(),
        ..SweptRuns::default()
    };
    let mut nodes_left = Vec::new();
    for prefix in &domains {
        let Some(domain) = domain_config(config, prefix) else {
            continue;
        };
        swept.dead_nodes += remove_dead_nodes(&domain);
        swept.dead_nodes += remove_dead_nodes_without_details(&domain, prefix);
        nodes_left.push((prefix.clone(), living_nodes(&domain)));
    }
    for (prefix, _) in nodes_left.iter().filter(|(_, n)| *n == Some(0)) {
        // A domain within this one (a host's, `iox2_etic_ID_hplant_`) shares its names' start.
        let inner_alive = nodes_left
            .iter()
            .any(|(p, n)| p.starts_with(prefix.as_str()) && *n != Some(0));
        if !inner_alive {
            if let Some(domain) = domain_config(config, prefix) {
                swept.orphan_files += remove_quiet_orphans(&domain, prefix);
            }
        }
    }
    swept
}

/// `config` with the prefix of another domain.
fn domain_config(config: &Config, prefix: &str) -> Option<Config> {
    let mut domain = config.clone();
    domain.global.prefix = FileName::new(prefix.as_bytes()).ok()?;
    Some(domain)
}

/// Removes the resources of the dead nodes of a domain; returns how many iceoryx2 cleaned.
fn remove_dead_nodes(domain: &Config) -> u64 {
    let mut cleaned = 0;
    let _ = Node::<ipc::Service>::list(domain, |state| {
        if let NodeState::Dead(view) = state {
            if view.try_remove_stale_resources().is_ok() {
                cleaned += 1;
            }
        }
        CallbackProgression::Continue
    });
    cleaned
}

/// Removes the dead nodes of a domain that iceoryx2 cannot clean, having no details to read: a
/// node killed while iceoryx2 cleaned it up, or while it was made. Such a node is provably
/// stale: iceoryx2 writes a node's details before its monitoring token, so a node being made is
/// not listed without them, and its token's lock says its process is gone. What is left of it
/// is its token and its directory, removed by name; returns how many.
fn remove_dead_nodes_without_details(domain: &Config, prefix: &str) -> u64 {
    let mut stale = Vec::new();
    let _ = Node::<ipc::Service>::list(domain, |state| {
        if let NodeState::Dead(view) = &state {
            if iceoryx2::node::NodeView::details(view).is_none() {
                stale.push(state.node_id().value().to_string());
            }
        }
        CallbackProgression::Continue
    });
    let node_dir = PathBuf::from(domain.global.node_dir().as_str());
    let mut removed = 0;
    for id in &stale {
        let token = format!("{prefix}{id}.");
        let own_dir = node_dir.join(id);
        let mut files: Vec<PathBuf> = names_in(&node_dir)
            .into_iter()
            .filter(|(n, is_dir)| !is_dir && n.starts_with(&token))
            .map(|(n, _)| node_dir.join(n))
            .collect();
        let in_dir = names_in(&own_dir);
        // Another domain's files, or something not iceoryx2's, in its directory: not ours.
        if in_dir
            .iter()
            .any(|(n, is_dir)| *is_dir || !n.starts_with(prefix))
        {
            continue;
        }
        files.extend(in_dir.into_iter().map(|(n, _)| own_dir.join(n)));
        for f in &files {
            let _ = std::fs::remove_file(f);
        }
        let _ = std::fs::remove_dir(&own_dir);
        removed += 1;
    }
    removed
}

/// The names in `dir`, each with whether it is a directory.
fn names_in(dir: &Path) -> Vec<(String, bool)> {
    std::fs::read_dir(dir)
        .into_iter()
        .flatten()
        .flatten()
        .map(|e| {
            let is_dir = e.file_type().is_ok_and(|t| t.is_dir());
            (e.file_name().to_string_lossy().into_owned(), is_dir)
        })
        .collect()
}

/// The nodes of a domain that may be alive (alive, or not ours to tell), `None` if they cannot
/// be listed. A dead node iceoryx2 could not clean (one killed while it was made, whose details
/// are missing, sends the cleanup to iceoryx2's global configuration) and an undefined one are
/// left to the quiet rule with the domain's other files.
fn living_nodes(domain: &Config) -> Option<usize> {
    let mut nodes = 0;
    Node::<ipc::Service>::list(domain, |state| {
        if matches!(state, NodeState::Alive(_) | NodeState::Inaccessible(_)) {
            nodes += 1;
        }
        CallbackProgression::Continue
    })
    .ok()
    .map(|_| nodes)
}

/// Removes the files of a domain without a living node once all of them have been left
/// unchanged for [`QUIET_FOR`]; returns how many. The domain's counter segment goes through
/// iceoryx2.
fn remove_quiet_orphans(domain: &Config, prefix: &str) -> u64 {
    let files = files_of(domain, prefix);
    let quiet = |f: &PathBuf| {
        std::fs::symlink_metadata(f)
            .and_then(|m| m.modified())
            .is_ok_and(|t| {
                SystemTime::now()
                    .duration_since(t)
                    .is_ok_and(|age| age >= QUIET_FOR)
            })
    };
    // /dev/shm is every root's and every user's: a domain none of whose names is under this
    // root may be a live run of another root (ETIC_IPC_ROOT, another XDG_RUNTIME_DIR), whose
    // segments do not change their times when written through their mappings. Only a lone
    // counter segment, which iceoryx2 leaves after the rest of a run is gone, is taken for such
    // a domain's.
    let under_root = files.iter().any(|f| !f.starts_with(SHM_DIR));
    let only_counter = files
        .iter()
        .all(|f| f.to_string_lossy().ends_with(".global_mgmt"));
    if files.is_empty() || !(under_root || only_counter) || !files.iter().all(quiet) {
        return 0;
    }
    let node_dir = PathBuf::from(domain.global.node_dir().as_str());
    let mut removed = 0;
    for f in &files {
        let is_file = std::fs::symlink_metadata(f).is_ok_and(|m| m.is_file());
        if is_file && !f.to_string_lossy().ends_with(".global_mgmt") {
            removed += u64::from(std::fs::remove_file(f).is_ok());
            // The node's own directory, once it holds nothing more.
            if let Some(dir) = f
                .parent()
                .filter(|d| d.parent() == Some(node_dir.as_path()))
            {
                let _ = std::fs::remove_dir(dir);
            }
        }
    }
    // SAFETY: no node of the domain is alive and nothing of it changed for QUIET_FOR, so no
    // process uses its counter segment.
    if unsafe { iceoryx2::testing::remove_global_mgmt_segment::<ipc::Service>(domain) }
        .unwrap_or(false)
    {
        removed += 1;
    }
    removed
}

/// The files of the domain of `prefix` in /dev/shm and under iceoryx2's root: in the root
/// itself, its service and node directories and each node's directory.
fn files_of(domain: &Config, prefix: &str) -> Vec<PathBuf> {
    use std::os::unix::fs::MetadataExt;
    // SAFETY: geteuid cannot fail.
    let me = unsafe { libc::geteuid() };
    let mut found = Vec::new();
    // Only this user's: run as root, etic would otherwise take other users' segments too.
    let mut look = |dir: &Path| {
        for entry in std::fs::read_dir(dir).into_iter().flatten().flatten() {
            let ours = entry.metadata().is_ok_and(|m| m.uid() == me);
            if ours && entry.file_name().to_string_lossy().starts_with(prefix) {
                found.push(entry.path());
            }
        }
    };
    look(Path::new(SHM_DIR));
    // Event connections lie in the root itself.
    look(&PathBuf::from(domain.global.root_path().as_str()));
    look(&PathBuf::from(domain.global.service_dir().as_str()));
    let node_dir = PathBuf::from(domain.global.node_dir().as_str());
    look(&node_dir);
    for entry in std::fs::read_dir(&node_dir).into_iter().flatten().flatten() {
        if entry.file_type().is_ok_and(|t| t.is_dir()) {
            look(&entry.path());
        }
    }
    found
}

/// What the live nodes of a domain hold: the files a process still attached to a finished run
/// (`etic watch`) keeps, which are not the run's leftovers. A file is held when it lies in a live
/// node's directory, or its name carries the id of a live node, of one of its ports, of a service
/// it has opened (hash or unique id), or is the domain's counter segment while any node lives.
#[derive(Debug, Default)]
pub struct LiveHoldings {
    /// Live node ids, their port ids, the hashes and unique ids of their services.
    ids: std::collections::HashSet<String>,
    node_ids: std::collections::HashSet<String>,
    counter_suffix: String,
}

impl LiveHoldings {
    /// What the live nodes of the domain of `domain` (its prefix) hold now.
    pub fn of(domain: &Config) -> Self {
        let mut held = Self {
            counter_suffix: domain.global.node.global_mgmt_suffix.as_str().to_string(),
            ..Self::default()
        };
        let _ = Node::<ipc::Service>::list(domain, |state| {
            if let NodeState::Alive(_) = &state {
                held.node_ids.insert(state.node_id().value().to_string());
            }
            CallbackProgression::Continue
        });
        let prefix = domain.global.prefix.as_str().to_string();
        let node_dir = PathBuf::from(domain.global.node_dir().as_str());
        for id in &held.node_ids {
            // `PREFIX<port id>.port_tag`, `PREFIX<service hash>.service_tag`.
            for (name, _) in names_in(&node_dir.join(id)) {
                if let Some((stem, _)) = name
                    .strip_prefix(prefix.as_str())
                    .and_then(|n| n.split_once('.'))
                {
                    held.ids.insert(stem.to_string());
                }
            }
        }
        held.ids.extend(held.node_ids.iter().cloned());
        let node_ids = &held.node_ids;
        let mut services = Vec::new();
        let _ = <ipc::Service as iceoryx2::service::Service>::list(domain, |service| {
            let used = service.dynamic_details.as_ref().is_some_and(|d| {
                d.nodes.iter().any(|n| {
                    matches!(n, NodeState::Alive(_))
                        && node_ids.contains(&n.node_id().value().to_string())
                })
            });
            if used {
                let id = service.static_details.unique_service_id();
                services.push(
                    iceoryx2::testing::dynamic_config_name(id)
                        .as_str()
                        .to_string(),
                );
                services.push(service.static_details.service_hash().as_str().to_string());
            }
            CallbackProgression::Continue
        });
        held.ids.extend(services);
        held
    }

    /// Whether a live node holds the file at `path`.
    pub fn holds(&self, path: &Path) -> bool {
        if self.node_ids.is_empty() {
            return false;
        }
        let in_live_node_dir = path
            .parent()
            .and_then(Path::file_name)
            .is_some_and(|d| self.node_ids.contains(d.to_string_lossy().as_ref()));
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        in_live_node_dir
            || name.ends_with(&self.counter_suffix)
            || name.split(['_', '.']).any(|token| self.ids.contains(token))
    }
}

/// The prefixes of the etic domains that have a name under the root path of `config` or in
/// /dev/shm.
pub fn etic_domains(config: &Config) -> BTreeSet<String> {
    let node = &config.global.node;
    let details = format!("node{}", node.static_config_suffix.as_str());
    let monitor = node.monitor_suffix.as_str().to_string();
    let mut domains: BTreeSet<String> = BTreeSet::new();
    let node_dir = PathBuf::from(config.global.node_dir().as_str());
    for (name, is_dir) in names_in(&node_dir) {
        if is_dir {
            let in_dir = names_in(&node_dir.join(&name));
            domains.extend(
                in_dir
                    .iter()
                    .filter_map(|(f, _)| f.strip_suffix(details.as_str()))
                    .map(str::to_string),
            );
        } else if let Some((before, _)) = name.split_once(monitor.as_str()) {
            // `PREFIX` then the node id's digits.
            domains.insert(
                before
                    .trim_end_matches(|c: char| c.is_ascii_digit())
                    .to_string(),
            );
        }
    }
    let service_dir = PathBuf::from(config.global.service_dir().as_str());
    for dir in [service_dir.as_path(), Path::new(SHM_DIR)] {
        for (name, _) in names_in(dir) {
            if let Some(prefix) = prefix_before_hash(&name) {
                domains.insert(prefix.to_string());
            }
        }
    }
    domains
        .into_iter()
        .filter(|p| p.starts_with(ETIC_PREFIX) && p.ends_with('_') && p.len() > ETIC_PREFIX.len())
        .collect()
}

/// The prefix of a service's or a segment's name: what comes before the first 40 lowercase hex
/// digits that follow a `_` and end the name's stem (`PREFIX` `HASH` then `.service` or `_...`).
fn prefix_before_hash(name: &str) -> Option<&str> {
    const HASH: usize = 40;
    let bytes = name.as_bytes();
    (ETIC_PREFIX.len()..bytes.len().saturating_sub(HASH))
        .find(|&p| {
            bytes[p - 1] == b'_'
                && bytes[p..p + HASH]
                    .iter()
                    .all(|b| b.is_ascii_digit() || (b'a'..=b'f').contains(b))
                && matches!(bytes.get(p + HASH), None | Some(b'_' | b'.'))
        })
        .map(|p| &name[..p])
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A configuration whose root is a directory of the test's own, with an etic prefix.
    fn private_config(root: &Path, prefix: &str) -> Config {
        let mut config = Config::default();
        let root = iceoryx2::prelude::Path::new(root.to_str().unwrap().as_bytes()).unwrap();
        config.global.set_root_path(&root);
        config.global.prefix = FileName::new(prefix.as_bytes()).unwrap();
        config
    }

    /// Sets the last change of `path` to `age` ago.
    fn age_file(path: &Path, age: Duration) {
        let when = SystemTime::now() - age;
        let file = std::fs::File::options().write(true).open(path).unwrap();
        file.set_modified(when).unwrap();
    }

    // A domain with segments in /dev/shm but no name under this root may be a live run of
    // another root (whose segments' times do not move as they are written): left alone, however
    // quiet, but for a lone counter segment.
    #[test]
    fn segments_of_a_domain_under_another_root_stay() {
        let root = tempfile::tempdir().unwrap();
        let config = private_config(root.path(), "iox2_etic_unitown_");
        let prefix = format!("iox2_etic_unitother{}_", std::process::id());
        let segment = Path::new(SHM_DIR).join(format!("{prefix}{}.dynamic", "cd".repeat(20)));
        std::fs::write(&segment, b"").unwrap();
        age_file(&segment, QUIET_FOR + Duration::from_secs(1));
        assert!(etic_domains(&config).contains(&prefix));
        sweep_dead_runs(&config);
        let kept = segment.exists();
        let _ = std::fs::remove_file(&segment);
        assert!(kept, "a segment of a domain under another root was removed");
    }

    // Under a root of its own: a live node is found and left alone; files no node owns are
    // left while they are young, and removed once quiet.
    #[test]
    fn a_live_node_stays_and_quiet_orphans_go() {
        let root = tempfile::tempdir().unwrap();
        let (live_prefix, gone_prefix) = (
            format!("iox2_etic_unitlive{}_", std::process::id()),
            format!("iox2_etic_unitgone{}_", std::process::id()),
        );
        let live = private_config(root.path(), &live_prefix);
        let node = NodeBuilder::new()
            .config(&live)
            .create::<ipc::Service>()
            .unwrap();
        let services = root.path().join("services");
        std::fs::create_dir_all(&services).unwrap();
        let orphan = services.join(format!("{gone_prefix}{}.service", "ab".repeat(20)));
        std::fs::write(&orphan, b"").unwrap();
        let domains = etic_domains(&live);
        assert!(
            domains.contains(&live_prefix) && domains.contains(&gone_prefix),
            "{domains:?}"
        );
        // (/dev/shm is the machine's: what other dead runs left there may be swept too.)
        sweep_dead_runs(&live);
        assert!(orphan.exists());
        age_file(&orphan, QUIET_FOR + Duration::from_secs(1));
        let swept = sweep_dead_runs(&live);
        assert!(swept.orphan_files >= 1);
        assert!(!orphan.exists());
        let mut alive = 0;
        Node::<ipc::Service>::list(&live, |state| {
            alive += usize::from(matches!(state, NodeState::Alive(_)));
            CallbackProgression::Continue
        })
        .unwrap();
        assert_eq!(alive, 1);
        let held = LiveHoldings::of(&live);
        let id = node.id().value().to_string();
        assert!(held.holds(&root.path().join("nodes").join(&id).join("x")));
        assert!(!held.holds(&orphan));
        drop(node);
        // SAFETY: the domain's only node is gone; its counter segment is the test's to remove.
        unsafe { iceoryx2::testing::remove_global_mgmt_segment::<ipc::Service>(&live) }.unwrap();
    }

    #[test]
    fn a_domains_prefix_is_read_off_its_names() {
        let hash = "0354a209029e7d094a819e2d4030ea331e6caaf0";
        assert_eq!(
            prefix_before_hash(&format!("iox2_etic_r1_{hash}_2376.data")),
            Some("iox2_etic_r1_")
        );
        assert_eq!(
            prefix_before_hash(&format!("iox2_etic_a_b_hplant_{hash}.service")),
            Some("iox2_etic_a_b_hplant_")
        );
        assert_eq!(prefix_before_hash("iox2_etic_r1_node.details"), None);
        assert_eq!(prefix_before_hash(&format!("iox2_etic_{hash}")), None);
    }
}
