//! The record of one given action, what `sgim record` writes: the same file as a run's, with a
//! single episode and its 3D replay, written on the caller's thread.

use super::batch::EncodedBatch;
use super::encoder::{EpisodeEncoder, EpisodeView};
use super::mcap_file::{McapFile, RecordSummary};
use super::writer::RecordWriter;
use super::{messages, scene, RecordError};
use common::{Action, Episode, Setup};
use std::collections::BTreeMap;
use std::path::Path;

/// Records one action of a setup, executed from the reset state, with its 3D replay when the
/// setup's arm is a YuMi: what `sgim record` writes.
pub fn record_action(
    path: &Path,
    setup: &Setup,
    action: &Action,
    seed: u64,
) -> Result<(Episode, RecordSummary), RecordError> {
    let world = setup.world();
    let episode = world.execute(action, &mut common::seeded_rng(seed))?;
    let with_scene = world.embodiment().as_yumi().is_some();
    let mut metadata = BTreeMap::new();
    metadata.insert("setup".into(), setup.name.clone());
    metadata.insert("seed".into(), seed.to_string());
    let topics: Vec<&'static str> = if with_scene {
        vec![messages::EPISODES, scene::ARM, scene::TABLE, scene::TF]
    } else {
        vec![messages::EPISODES]
    };
    let file = McapFile::create(path, &topics, world.spaces(), metadata, None)?;
    let mut writer = RecordWriter::new(file, world.clone(), 1);
    let mut encoder = EpisodeEncoder::new(world.clone(), 1);
    let mut batch = EncodedBatch::default();
    encoder.episode(
        &EpisodeView {
            iteration: 0,
            goal: None,
            strategy: "given",
            kind: "given",
            teacher: None,
            teacher_failed: None,
            action,
            procedure: None,
            episode: &episode,
        },
        &[],
        &mut batch,
    );
    writer.write(&mut batch)?;
    let summary = writer.finish()?;
    Ok((episode, summary))
}
