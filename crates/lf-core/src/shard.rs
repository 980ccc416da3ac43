//! Shards: one N-th of a long job (a light field's st rows, an image's
//! rows) computed on its own — by another process, on another machine — and
//! merged back into exactly the output the whole job would have written.
//!
//! A job is cut into *units* (a slab's st row, an image row) whose costs
//! are estimated up front by a small deterministic pilot, and the units are
//! split into N contiguous runs of about equal cost ([`partition`]). Every
//! shard recomputes the same plan, so shards need no coordination; every
//! random number derives from (seed, sample, path), so a unit computed in a
//! shard equals the same unit computed in the whole job bit for bit.
//!
//! A shard file is a container ([`crate::container`], magic `LFSHARD1`)
//! whose header ([`ShardHeader`]) holds the shard's number and count, the
//! plan, the job (everything the result depends on: inputs' checksums,
//! parameters, the producing program) and one entry per unit with the
//! sections of its data. [`ShardSet::open`] checks a set of shard files
//! before anything is merged: same job, same count and plan, every shard
//! present once, each holding exactly its units.
//!
//! ```
//! use lf_core::shard::{partition, ShardSpec};
//! let spec: ShardSpec = "2/3".parse().unwrap();
//! assert_eq!((spec.index, spec.count), (2, 3));
//! // Six units, the last three twice as costly, in three runs: units
//! // 0..3, 3..4 and 4..6.
//! let plan = partition(&[1, 1, 1, 2, 2, 2], 3).unwrap();
//! assert_eq!(plan, vec![0, 3, 4, 6]);
//! assert_eq!(spec.units(&plan), 3..4);
//! ```

use std::collections::BTreeMap;
use std::ops::Range;
use std::path::{Path, PathBuf};

use rayon::prelude::*;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

use crate::container::{Codec, Format, Reader, Section, SectionsBuilder};
use crate::fsio::{Output, OutputKind};
use crate::CoreError;

/// The container format of shard files.
pub const SHARD_FORMAT: Format = Format {
    magic: b"LFSHARD1",
    what: "shard file",
};
/// The `format` field of every shard header.
pub const SHARD_FORMAT_NAME: &str = "lf-shard";
/// The shard format version this code writes and reads.
pub const SHARD_VERSION: u32 = 1;
/// Most shards one job may be cut into.
pub const MAX_SHARDS: u32 = 4096;

/// A shard file as an output: an earlier shard file (of any job) may be
/// replaced, so that a retried task overwrites its own earlier attempt.
pub const SHARD_OUTPUT: OutputKind = OutputKind {
    what: "shard file",
    dir: false,
    recognise: |p| crate::container::is_format(p, &SHARD_FORMAT),
};

/// Which shard of how many: `I/N`, I in 1..=N.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ShardSpec {
    /// The shard's number, 1-based (as Slurm's array task ids usually are).
    pub index: u32,
    /// Shards in the job.
    pub count: u32,
}

impl std::str::FromStr for ShardSpec {
    type Err = String;
    fn from_str(s: &str) -> Result<ShardSpec, String> {
        let bad = || format!("`{s}` is not I/N (shard I of N, 1 <= I <= N <= {MAX_SHARDS}; for example 2/8)");
        let (i, n) = s.split_once('/').ok_or_else(bad)?;
        let index: u32 = i.trim().parse().map_err(|_| bad())?;
        let count: u32 = n.trim().parse().map_err(|_| bad())?;
        if count == 0 || count > MAX_SHARDS {
            return Err(format!("`{s}`: the shard count N must be 1..={MAX_SHARDS}"));
        }
        if index == 0 || index > count {
            return Err(format!(
                "`{s}`: the shard number I must be 1..={count} (shards are numbered from 1)"
            ));
        }
        Ok(ShardSpec { index, count })
    }
}

impl std::fmt::Display for ShardSpec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

impl ShardSpec {
    /// The units this shard computes under `plan` (from [`partition`]).
    pub fn units(&self, plan: &[u32]) -> Range<u32> {
        plan[self.index as usize - 1]..plan[self.index as usize]
    }
}

/// Splits units of the given estimated `costs` (in job order) into `count`
/// contiguous runs of about equal total cost: run k is
/// `plan[k]..plan[k + 1]`, every run non-empty. Deterministic (integer
/// arithmetic), so every shard computes the same plan. Errors where there
/// are fewer units than shards.
pub fn partition(costs: &[u64], count: u32) -> Result<Vec<u32>, CoreError> {
    let units = costs.len() as u64;
    if count == 0 || count > MAX_SHARDS {
        return Err(CoreError::Param {
            name: "shard",
            message: format!("the shard count must be 1..={MAX_SHARDS}, not {count}"),
        });
    }
    if units < count as u64 {
        return Err(CoreError::Param {
            name: "shard",
            message: format!(
                "{count} shards but only {units} units of work (st rows of the slabs, or image rows): use at most {units} shards"
            ),
        });
    }
    // A unit costs at least 1, so that runs of free units still split.
    let prefix: Vec<u128> = std::iter::once(0)
        .chain(costs.iter().scan(0u128, |s, &c| {
            *s += c.max(1) as u128;
            Some(*s)
        }))
        .collect();
    let total = *prefix.last().expect("at least one unit");
    let n = count as u128;
    let mut plan = vec![0u32];
    for k in 1..count {
        let goal = total * k as u128 / n;
        // The boundary whose prefix is nearest the goal...
        let after = prefix.partition_point(|&p| p < goal);
        let b = if after > 0 && goal - prefix[after - 1] <= prefix[after].saturating_sub(goal) {
            after - 1
        } else {
            after
        } as u64;
        // ...leaving every run at least one unit.
        let lo = *plan.last().expect("plan starts at 0") as u64 + 1;
        let hi = units - (count - k) as u64;
        plan.push(b.clamp(lo, hi) as u32);
    }
    plan.push(units as u32);
    Ok(plan)
}

/// Work done by one shard, for the merge's report and the harness.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ShardStats {
    /// Paths traced (or lookups made).
    pub paths: u64,
    /// Rays traced.
    pub rays: u64,
    /// Wall time of the shard's own work (pilot included), seconds.
    pub seconds: f64,
    /// Wall time of the cost-estimating pilot, seconds.
    pub pilot_seconds: f64,
}

/// What one shard did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShardReport {
    /// Units computed by the shard, and the job's total.
    pub units: (u32, u32),
    /// Work and time.
    pub stats: ShardStats,
    /// Bytes of the shard file.
    pub file_bytes: u64,
}

/// One unit's data in a shard file: its number in the job and its sections.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UnitEntry {
    /// The unit's number in the job.
    pub unit: u32,
    /// Its data, in the order the job kind defines.
    pub sections: Vec<Section>,
}

/// The header of a shard file. `J` is the job: everything the result
/// depends on, equal in every shard of one job.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ShardHeader<J> {
    /// Always [`SHARD_FORMAT_NAME`].
    pub format: String,
    /// [`SHARD_VERSION`].
    pub version: u32,
    /// This shard's number, 1-based.
    pub shard: u32,
    /// Shards in the job.
    pub count: u32,
    /// The job's plan ([`partition`]): shard I holds units
    /// `plan[I-1]..plan[I]`.
    pub plan: Vec<u32>,
    /// The job.
    pub job: J,
    /// Sections shared by the job (the scene of a geometry proxy), the same
    /// bytes in every shard.
    pub shared: Vec<Section>,
    /// This shard's units, in order.
    pub units: Vec<UnitEntry>,
    /// What the shard did.
    pub stats: ShardStats,
}

/// What a shard writes: raw bytes per unit and per shared item, stored
/// zstd-compressed (level 1, in parallel).
pub struct ShardData {
    /// Shared sections' bytes.
    pub shared: Vec<Vec<u8>>,
    /// Per unit (numbered from `first_unit`), its sections' bytes.
    pub units: Vec<Vec<Vec<u8>>>,
}

/// zstd level of shard sections: fast, since a shard file lives only
/// until the merge.
const SHARD_ZSTD_LEVEL: i32 = 1;

fn compress(raw: &[u8]) -> Result<Vec<u8>, CoreError> {
    zstd::bulk::compress(raw, SHARD_ZSTD_LEVEL).map_err(|e| CoreError::Write {
        path: PathBuf::from("(in memory)"),
        message: format!("zstd: {e}"),
    })
}

/// Writes shard `spec` of a job (atomically, as every output): the header
/// from `job`, `plan` and `stats`, the data compressed in parallel.
pub fn write_shard<J: Serialize>(
    out: &Output,
    spec: ShardSpec,
    plan: &[u32],
    job: &J,
    data: &ShardData,
    stats: ShardStats,
) -> Result<u64, CoreError> {
    let first = spec.units(plan).start;
    let shared: Vec<Vec<u8>> = data.shared.par_iter().map(|b| compress(b)).collect::<Result<_, _>>()?;
    let units: Vec<Vec<Vec<u8>>> = data
        .units
        .par_iter()
        .map(|u| u.iter().map(|b| compress(b)).collect::<Result<Vec<_>, _>>())
        .collect::<Result<_, _>>()?;
    let mut b = SectionsBuilder::new();
    let raw_len = |x: &Vec<u8>| x.len() as u64;
    let shared_sections = shared
        .into_iter()
        .zip(data.shared.iter().map(raw_len))
        .map(|(s, raw)| b.add_stored(s, raw, Codec::Zstd))
        .collect();
    let unit_entries = units
        .into_iter()
        .zip(&data.units)
        .enumerate()
        .map(|(k, (stored, raws))| UnitEntry {
            unit: first + k as u32,
            sections: stored
                .into_iter()
                .zip(raws.iter().map(raw_len))
                .map(|(s, raw)| b.add_stored(s, raw, Codec::Zstd))
                .collect(),
        })
        .collect();
    let header = ShardHeader {
        format: SHARD_FORMAT_NAME.into(),
        version: SHARD_VERSION,
        shard: spec.index,
        count: spec.count,
        plan: plan.to_vec(),
        job,
        shared: shared_sections,
        units: unit_entries,
        stats,
    };
    b.write(out, &SHARD_FORMAT, &header)
}

/// The `kind` field of a shard file's job (`light-field`, `image`), for
/// choosing how to merge it; checks the file's container first.
pub fn job_kind(path: &Path) -> Result<String, CoreError> {
    let r = Reader::open(path, &SHARD_FORMAT)?;
    let v: serde_json::Value = r.parse()?;
    v.get("job")
        .and_then(|j| j.get("kind"))
        .and_then(|k| k.as_str())
        .map(str::to_string)
        .ok_or_else(|| CoreError::Corrupt {
            path: path.to_path_buf(),
            message: "the shard header has no job kind".into(),
        })
}

/// A complete, consistent set of shard files of one job, checked by
/// [`ShardSet::open`].
pub struct ShardSet<J> {
    /// The job, equal in every shard.
    pub job: J,
    /// The plan, equal in every shard.
    pub plan: Vec<u32>,
    /// Per shard (in order 1..=N), its file and header.
    pub shards: Vec<(PathBuf, ShardHeader<J>)>,
}

fn shards_error(message: impl Into<String>) -> CoreError {
    CoreError::Shards {
        message: message.into(),
    }
}

/// The top-level fields in which two jobs differ, with both values (long
/// ones shortened); only the kind where the kinds differ.
fn job_differences(a: &serde_json::Value, b: &serde_json::Value) -> Vec<String> {
    let (Some(a), Some(b)) = (a.as_object(), b.as_object()) else {
        return vec!["their jobs' form".into()];
    };
    let show = |v: Option<&serde_json::Value>| {
        let t = v.map_or("(absent)".to_string(), |v| v.to_string());
        if t.chars().count() > 72 {
            format!("{}…", t.chars().take(71).collect::<String>())
        } else {
            t
        }
    };
    let keys: Vec<&str> = if a.get("kind") != b.get("kind") {
        vec!["kind"]
    } else {
        let all: std::collections::BTreeSet<&str> = a.keys().chain(b.keys()).map(String::as_str).collect();
        all.into_iter().filter(|k| a.get(*k) != b.get(*k)).collect()
    };
    keys.into_iter()
        .map(|k| format!("`{k}` ({} vs {})", show(a.get(k)), show(b.get(k))))
        .collect()
}

impl<J: DeserializeOwned + Serialize + PartialEq + Clone + Sync> ShardSet<J> {
    /// Opens and checks every shard file: each a readable shard of this
    /// format and version; all of one job (same job fields — inputs'
    /// checksums, parameters, program — count and plan, else the error
    /// names the fields that differ and the files); every shard 1..=N
    /// present exactly once (else the missing or duplicated numbers are
    /// named); each holding exactly the units the plan gives it, each with
    /// `sections_per_unit` sections. Nothing is read beyond the headers.
    pub fn open(paths: &[PathBuf], sections_per_unit: usize) -> Result<ShardSet<J>, CoreError> {
        if paths.is_empty() {
            return Err(shards_error("no shard files given"));
        }
        let mut by_index: BTreeMap<u32, (PathBuf, ShardHeader<J>)> = BTreeMap::new();
        let mut first: Option<(PathBuf, serde_json::Value, Option<u64>, serde_json::Value)> = None;
        for p in paths {
            let r = Reader::open(p, &SHARD_FORMAT)?;
            let v: serde_json::Value = r.parse()?;
            let corrupt = |m: String| CoreError::Corrupt {
                path: p.clone(),
                message: m,
            };
            if v.get("format").and_then(|f| f.as_str()) != Some(SHARD_FORMAT_NAME) {
                return Err(corrupt("not a shard file (format is not lf-shard)".into()));
            }
            let version = v.get("version").and_then(|x| x.as_u64());
            if version != Some(SHARD_VERSION as u64) {
                return Err(corrupt(format!(
                    "shard format version {} (this program reads version {SHARD_VERSION}); rebuild the shards with this program",
                    version.map_or("?".into(), |x| x.to_string())
                )));
            }
            let job = v.get("job").cloned().unwrap_or_default();
            let count = v.get("count").and_then(|x| x.as_u64());
            let plan = v.get("plan").cloned().unwrap_or_default();
            match &first {
                None => first = Some((p.clone(), job, count, plan)),
                Some((fp, fjob, fcount, fplan)) => {
                    if *fjob != job {
                        return Err(shards_error(format!(
                            "{} and {} are shards of different jobs: they differ in {}",
                            fp.display(),
                            p.display(),
                            job_differences(fjob, &job).join(", ")
                        )));
                    }
                    if *fcount != count || *fplan != plan {
                        return Err(shards_error(format!(
                            "{} is a shard of {} and {} of {} (or their plans differ): they are not of one sharded run",
                            fp.display(),
                            fcount.map_or("?".into(), |c| c.to_string()),
                            p.display(),
                            count.map_or("?".into(), |c| c.to_string())
                        )));
                    }
                }
            }
            let h: ShardHeader<J> = r.parse()?;
            if h.count == 0
                || h.count > MAX_SHARDS
                || h.plan.len() != h.count as usize + 1
                || h.plan.windows(2).any(|w| w[0] >= w[1])
                || h.plan[0] != 0
            {
                return Err(corrupt("the shard plan is malformed".into()));
            }
            if h.shard == 0 || h.shard > h.count {
                return Err(corrupt(format!("shard number {} is outside 1..={}", h.shard, h.count)));
            }
            let spec = ShardSpec {
                index: h.shard,
                count: h.count,
            };
            let want: Vec<u32> = spec.units(&h.plan).collect();
            let got: Vec<u32> = h.units.iter().map(|u| u.unit).collect();
            if want != got {
                return Err(corrupt(format!(
                    "shard {spec} should hold units {}..{} of the plan but holds {}",
                    want[0],
                    want[want.len() - 1] + 1,
                    if got.is_empty() {
                        "none".to_string()
                    } else {
                        format!("{} units from {}", got.len(), got[0])
                    }
                )));
            }
            if h.units.iter().any(|u| u.sections.len() != sections_per_unit) {
                return Err(corrupt("the shard's sections do not match its job kind".into()));
            }
            if let Some((other, _)) = by_index.get(&h.shard) {
                return Err(shards_error(format!(
                    "shard {spec} is given twice: {} and {}",
                    other.display(),
                    p.display()
                )));
            }
            by_index.insert(h.shard, (p.clone(), h));
        }
        let (count, plan) = {
            let (_, h) = by_index.values().next().expect("at least one shard");
            (h.count, h.plan.clone())
        };
        let missing: Vec<String> = (1..=count)
            .filter(|i| !by_index.contains_key(i))
            .map(|i| format!("{i}/{count}"))
            .collect();
        if !missing.is_empty() {
            return Err(shards_error(format!(
                "the set is incomplete: {} of {count} shards given, missing shard{} {}; build {} (with the same arguments) and merge again",
                count as usize - missing.len(),
                if missing.len() == 1 { "" } else { "s" },
                missing.join(", "),
                if missing.len() == 1 { "it" } else { "them" }
            )));
        }
        let shards: Vec<(PathBuf, ShardHeader<J>)> = by_index.into_values().collect();
        Ok(ShardSet {
            job: shards[0].1.job.clone(),
            plan,
            shards,
        })
    }

    /// Total work of all shards.
    pub fn stats(&self) -> ShardStats {
        self.shards.iter().fold(ShardStats::default(), |a, (_, h)| ShardStats {
            paths: a.paths + h.stats.paths,
            rays: a.rays + h.stats.rays,
            seconds: a.seconds + h.stats.seconds,
            pilot_seconds: a.pilot_seconds + h.stats.pilot_seconds,
        })
    }

    /// Bytes of all shard files.
    pub fn file_bytes(&self) -> u64 {
        self.shards
            .iter()
            .map(|(p, _)| std::fs::metadata(p).map_or(0, |m| m.len()))
            .sum()
    }

    /// The job's shared sections, read from the first shard, each of the
    /// size `expect` gives it.
    pub fn read_shared(&self, expect: &[u64]) -> Result<Vec<Vec<u8>>, CoreError> {
        let (path, h) = &self.shards[0];
        let mut r = Reader::open(path, &SHARD_FORMAT)?;
        h.shared
            .iter()
            .zip(expect)
            .map(|(s, &e)| r.section(s, e, "shared section"))
            .collect()
    }

    /// Reads the sections of the units in `units` (by number in the job),
    /// unit by unit in parallel, and hands each unit's decoded bytes to
    /// `take` with the unit's number; `expect` gives each section's size for
    /// a unit. Errors name the shard file.
    pub fn read_units(
        &self,
        units: std::ops::Range<u32>,
        expect: impl Fn(u32) -> Vec<u64> + Sync,
        take: impl Fn(u32, Vec<Vec<u8>>) -> Result<(), CoreError> + Sync,
    ) -> Result<(), CoreError> {
        let wanted: Vec<(&PathBuf, &UnitEntry)> = self
            .shards
            .iter()
            .flat_map(|(path, h)| h.units.iter().map(move |u| (path, u)))
            .filter(|(_, u)| units.contains(&u.unit))
            .collect();
        wanted.par_iter().try_for_each(|(path, u)| {
            let mut r = Reader::open(path, &SHARD_FORMAT)?;
            let sizes = expect(u.unit);
            let data = u
                .sections
                .iter()
                .zip(&sizes)
                .map(|(s, &e)| r.section(s, e, &format!("data of unit {}", u.unit)))
                .collect::<Result<Vec<_>, _>>()?;
            take(u.unit, data)
        })
    }
}

/// A summary of a shard file for people and scripts (`lf info`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ShardInfo {
    /// This shard's number, 1-based.
    pub shard: u32,
    /// Shards in the job.
    pub count: u32,
    /// The job's kind (`light-field`, `image`).
    pub kind: String,
    /// The units this shard holds (`start..end`) and the job's total.
    pub units: [u32; 3],
    /// The job, as recorded.
    pub job: serde_json::Value,
    /// What the shard did.
    pub stats: ShardStats,
    /// Bytes of the file.
    pub file_bytes: u64,
}

/// Reads a shard file's header and checks every section's bounds and
/// checksum (streamed, nothing kept), for `lf info`.
pub fn info(path: &Path) -> Result<ShardInfo, CoreError> {
    let mut r = Reader::open(path, &SHARD_FORMAT)?;
    let h: ShardHeader<serde_json::Value> = r.parse()?;
    let corrupt = |m: &str| CoreError::Corrupt {
        path: path.to_path_buf(),
        message: m.into(),
    };
    if h.format != SHARD_FORMAT_NAME || h.version != SHARD_VERSION {
        return Err(corrupt("not a shard file of this program's version"));
    }
    if h.plan.len() != h.count as usize + 1 || h.shard == 0 || h.shard > h.count {
        return Err(corrupt("the shard plan is malformed"));
    }
    for s in h.shared.iter().chain(h.units.iter().flat_map(|u| &u.sections)) {
        r.verify(s, "shard section")?;
    }
    let spec = ShardSpec {
        index: h.shard,
        count: h.count,
    };
    let units = spec.units(&h.plan);
    Ok(ShardInfo {
        shard: h.shard,
        count: h.count,
        kind: h.job.get("kind").and_then(|k| k.as_str()).unwrap_or("?").to_string(),
        units: [units.start, units.end, *h.plan.last().expect("a plan")],
        job: h.job,
        stats: h.stats,
        file_bytes: std::fs::metadata(path).map_or(0, |m| m.len()),
    })
}

/// The CRC-32 of a container file's header as stored in its preamble:
/// since the header holds every section's CRC, it fingerprints the whole
/// file's content without reading it (used to tie shards to one `.vlf`).
pub fn container_fingerprint(path: &Path, format: &Format) -> Result<u32, CoreError> {
    let r = Reader::open(path, format)?;
    Ok(crc32fast::hash(&r.header))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn specs_parse_and_refuse_what_is_not_i_of_n() {
        assert_eq!("3/8".parse::<ShardSpec>().unwrap(), ShardSpec { index: 3, count: 8 });
        for bad in ["5/4", "0/0", "0/4", "a/4", "1/b", "4", "", "1/5000", "-1/4"] {
            let e = bad.parse::<ShardSpec>().unwrap_err();
            assert!(e.contains(&format!("`{bad}`")), "{bad}: {e}");
        }
    }

    #[test]
    fn partitions_are_contiguous_non_empty_and_balanced() {
        // Equal costs: equal runs.
        assert_eq!(partition(&[5; 8], 4).unwrap(), vec![0, 2, 4, 6, 8]);
        // One heavy unit takes a run of its own.
        assert_eq!(partition(&[1, 1, 1, 1, 12, 1, 1, 1, 1], 3).unwrap(), vec![0, 4, 5, 9]);
        // Free units still split, and every run has a unit.
        assert_eq!(partition(&[0; 3], 3).unwrap(), vec![0, 1, 2, 3]);
        assert_eq!(partition(&[100, 0, 0, 0], 4).unwrap(), vec![0, 1, 2, 3, 4]);
        assert!(partition(&[1; 3], 4).is_err());
        assert!(partition(&[1; 3], 0).is_err());
        // Balance: the largest run is within one unit of the mean.
        let costs: Vec<u64> = (0..96).map(|i| 50 + (i * 37 % 11)).collect();
        let plan = partition(&costs, 8).unwrap();
        let total: u64 = costs.iter().sum();
        for w in plan.windows(2) {
            let run: u64 = costs[w[0] as usize..w[1] as usize].iter().sum();
            assert!(run.abs_diff(total / 8) <= 60, "run {run} against {}", total / 8);
        }
    }

    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    struct Job {
        kind: String,
        seed: u64,
    }

    fn write(dir: &Path, spec: ShardSpec, plan: &[u32], seed: u64) -> PathBuf {
        let p = dir.join(format!("s{}.shard", spec.index));
        let units = spec.units(plan).map(|u| vec![vec![u as u8; 10]]).collect();
        let job = Job {
            kind: "test".into(),
            seed,
        };
        let out = Output::prepare(&p, SHARD_OUTPUT, &[], false).unwrap();
        let data = ShardData {
            shared: vec![b"shared".to_vec()],
            units,
        };
        write_shard(&out, spec, plan, &job, &data, ShardStats::default()).unwrap();
        p
    }

    #[test]
    fn a_set_is_complete_consistent_and_reads_back() {
        let dir = tempfile::tempdir().unwrap();
        let plan = partition(&[1; 5], 3).unwrap();
        let spec = |i| ShardSpec { index: i, count: 3 };
        let paths: Vec<PathBuf> = (1..=3).map(|i| write(dir.path(), spec(i), &plan, 7)).collect();
        assert_eq!(job_kind(&paths[0]).unwrap(), "test");
        let set = ShardSet::<Job>::open(&paths, 1).unwrap();
        assert_eq!(set.read_shared(&[6]).unwrap(), vec![b"shared".to_vec()]);
        let seen = std::sync::Mutex::new(vec![]);
        set.read_units(
            0..5,
            |_| vec![10],
            |u, d| {
                assert_eq!(d, vec![vec![u as u8; 10]]);
                seen.lock().unwrap().push(u);
                Ok(())
            },
        )
        .unwrap();
        let mut seen = seen.into_inner().unwrap();
        seen.sort();
        assert_eq!(seen, vec![0, 1, 2, 3, 4]);

        // Missing, duplicated, or of another job: named errors.
        let e = ShardSet::<Job>::open(&paths[..2], 1).err().unwrap().to_string();
        assert!(e.contains("missing shard 3/3"), "{e}");
        let dup = vec![paths[0].clone(), paths[0].clone(), paths[1].clone()];
        let e = ShardSet::<Job>::open(&dup, 1).err().unwrap().to_string();
        assert!(e.contains("given twice"), "{e}");
        let other = dir.path().join("other");
        std::fs::create_dir(&other).unwrap();
        let odd = write(&other, spec(3), &plan, 8);
        let e = ShardSet::<Job>::open(&[paths[0].clone(), paths[1].clone(), odd], 1)
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("`seed` (7 vs 8)"), "{e}");
        // Truncated: the container names the file.
        let bytes = std::fs::read(&paths[2]).unwrap();
        std::fs::write(&paths[2], &bytes[..bytes.len() - 3]).unwrap();
        let set = ShardSet::<Job>::open(&paths, 1).unwrap();
        let e = set
            .read_units(0..5, |_| vec![10], |_, _| Ok(()))
            .unwrap_err()
            .to_string();
        assert!(e.contains("s3.shard") && e.contains("truncated"), "{e}");
    }
}
