//! The on-disk layout of a dataset: `scenes/<name>/` scene folders and
//! `episodes/<split>.json.gz` R2R-CE episode files.

use crate::episode::{scene_name, Episode, EpisodeError, EpisodeFile};
use std::path::{Path, PathBuf};

/// The three splits of R2R(-CE) and R2R-TopDown.
pub const SPLITS: [&str; 3] = ["train", "val_seen", "val_unseen"];

/// A dataset rooted at one folder.
#[derive(Debug, Clone)]
pub struct DatasetLayout {
    pub root: PathBuf,
}

impl DatasetLayout {
    pub fn new(root: impl Into<PathBuf>) -> Self {
        Self { root: root.into() }
    }

    pub fn scenes_dir(&self) -> PathBuf {
        self.root.join("scenes")
    }

    /// The scene folder an episode's `scene_id` points at.
    pub fn scene_dir(&self, scene_id: &str) -> PathBuf {
        self.scenes_dir().join(scene_name(scene_id))
    }

    pub fn episodes_file(&self, split: &str) -> PathBuf {
        self.root.join("episodes").join(format!("{split}.json.gz"))
    }

    /// VLN-CE's ground truth of `split` (expert actions and locations), beside its episodes.
    pub fn ground_truth_file(&self, split: &str) -> PathBuf {
        self.root
            .join("episodes")
            .join(format!("{split}_gt.json.gz"))
    }

    /// The episode of `split` whose id is `id`.
    pub fn episode(&self, split: &str, id: &str) -> Result<Episode, EpisodeError> {
        let path = self.episodes_file(split);
        EpisodeFile::read(&path)?
            .episodes
            .into_iter()
            .find(|e| e.episode_id.to_string() == id)
            .ok_or_else(|| EpisodeError::NotFound {
                path,
                episode: id.to_string(),
            })
    }

    pub fn root(&self) -> &Path {
        &self.root
    }
}
