//! VLN-CE's `instruction_vocab`: the word list an episode file's `instruction_tokens` index
//! into, with the fields habitat's `VocabDict` derives from it (`word2idx_dict`, `stoi`,
//! `itos`, `num_vocab`, `UNK_INDEX`, `PAD_INDEX`), and habitat's tokenizer (lower case,
//! `'s` split off, commas and question marks dropped, words and the runs of other characters
//! between them as tokens). VLN-CE's loader refuses a file without it.

use super::Extra;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeSet, HashMap};

/// Padding, index 0 as in R2R-CE's files.
pub const PAD: &str = "<PAD>";
/// Any word not in the list, index 1.
pub const UNK: &str = "<UNK>";
/// `instruction_tokens` length in R2R-CE's files (padded, or cut).
pub const MAX_TOKENS: usize = 200;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Vocab {
    pub word_list: Vec<String>,
    /// The derived fields as a file holds them (kept as read, so a real file round-trips).
    #[serde(flatten)]
    pub extra: Extra,
}

impl Vocab {
    /// `<PAD>`, `<UNK>`, then every token of `texts` in sorted order, with the derived fields.
    pub fn from_texts<'a>(texts: impl IntoIterator<Item = &'a str>) -> Self {
        let words: BTreeSet<String> = texts.into_iter().flat_map(tokenize).collect();
        let word_list: Vec<String> = [PAD, UNK]
            .into_iter()
            .map(String::from)
            .chain(words.into_iter().filter(|w| w != PAD && w != UNK))
            .collect();
        let index: serde_json::Map<String, serde_json::Value> = word_list
            .iter()
            .enumerate()
            .map(|(i, w)| (w.clone(), i.into()))
            .collect();
        let mut extra = Extra::new();
        extra.insert("word2idx_dict".into(), index.clone().into());
        extra.insert("stoi".into(), index.into());
        extra.insert("itos".into(), word_list.clone().into());
        extra.insert("num_vocab".into(), word_list.len().into());
        extra.insert("UNK_INDEX".into(), 1.into());
        extra.insert("PAD_INDEX".into(), 0.into());
        Self { word_list, extra }
    }

    /// Looks words up (builds the index once).
    pub fn indexer(&self) -> Indexer<'_> {
        let index: HashMap<&str, u32> = self
            .word_list
            .iter()
            .enumerate()
            .map(|(i, w)| (w.as_str(), i as u32))
            .collect();
        Indexer {
            unk: index.get(UNK).copied(),
            pad: index.get(PAD).copied().unwrap_or(0),
            index,
        }
    }
}

/// Word to index for one [`Vocab`].
pub struct Indexer<'a> {
    index: HashMap<&'a str, u32>,
    unk: Option<u32>,
    pad: u32,
}

impl Indexer<'_> {
    /// `sentence` as `instruction_tokens`: indices of its tokens (`<UNK>` for words not in
    /// the list; dropped if the list has no `<UNK>`), padded with `<PAD>` to [`MAX_TOKENS`].
    pub fn token_ids(&self, sentence: &str) -> Vec<u32> {
        let mut ids: Vec<u32> = tokenize(sentence)
            .iter()
            .filter_map(|t| self.index.get(t.as_str()).copied().or(self.unk))
            .take(MAX_TOKENS)
            .collect();
        ids.resize(MAX_TOKENS, self.pad);
        ids
    }
}

/// habitat's `tokenize`: lower case, `'s` split off, `,` and `?` removed, then runs of word
/// characters (letters, digits, `_`, `-`) and runs of anything else, each trimmed, empty
/// ones dropped.
pub fn tokenize(sentence: &str) -> Vec<String> {
    let s = sentence
        .to_lowercase()
        .replace("'s", " 's")
        .replace([',', '?'], "");
    let is_word = |c: char| c.is_alphanumeric() || c == '_' || c == '-';
    let mut tokens = Vec::new();
    let mut run = String::new();
    let mut run_is_word = false;
    for c in s.chars() {
        if !run.is_empty() && is_word(c) != run_is_word {
            tokens.push(std::mem::take(&mut run));
        }
        run_is_word = is_word(c);
        run.push(c);
    }
    tokens.push(run);
    tokens
        .iter()
        .map(|t| t.trim())
        .filter(|t| !t.is_empty())
        .map(String::from)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sentences_split_as_habitat_splits_them() {
        assert_eq!(
            tokenize("Walk past the table, then stop at Bob's bed. Done?"),
            [
                "walk", "past", "the", "table", "then", "stop", "at", "bob", "'", "s", "bed", ".",
                "done"
            ]
        );
        assert_eq!(
            tokenize("go up-stairs...  now"),
            ["go", "up-stairs", "...", "now"]
        );
    }

    #[test]
    fn a_vocabulary_indexes_pads_and_marks_unknown_words() {
        let v = Vocab::from_texts(["Go to the sofa.", "go to the bed"]);
        assert_eq!(
            v.word_list,
            ["<PAD>", "<UNK>", ".", "bed", "go", "sofa", "the", "to"]
        );
        assert_eq!(v.extra["num_vocab"], 8);
        assert_eq!(v.extra["word2idx_dict"]["sofa"], 5);
        assert_eq!(v.extra["itos"][5], "sofa");
        let ids = v.indexer().token_ids("Go to the fridge.");
        assert_eq!(ids.len(), MAX_TOKENS);
        assert_eq!(&ids[..6], &[4, 7, 6, 1, 2, 0]);
    }
}
