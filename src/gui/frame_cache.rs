//! Decoded frames kept in memory, least recently used evicted first, bounded in bytes. Seeking in
//! an H.264 video costs 50–560 ms while decoding the next frame costs ~18 ms, so the worker keeps
//! what it decoded (and what it read ahead) here.

use egui::ColorImage;
use std::collections::HashMap;
use std::sync::Arc;

/// A frame of one source, by the source's own frame index.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct FrameKey {
    /// The resolved path of the source.
    pub source: String,
    pub index: usize,
}

/// An LRU cache of decoded frames.
#[derive(Debug)]
pub struct FrameCache {
    budget_bytes: usize,
    used_bytes: usize,
    clock: u64,
    frames: HashMap<FrameKey, (Arc<ColorImage>, u64)>,
}

fn bytes_of(image: &ColorImage) -> usize {
    image.pixels.len() * 4
}

impl FrameCache {
    pub fn new(budget_bytes: usize) -> Self {
        Self { budget_bytes, used_bytes: 0, clock: 0, frames: HashMap::new() }
    }

    pub fn set_budget(&mut self, budget_bytes: usize) {
        self.budget_bytes = budget_bytes;
        self.evict_to(self.budget_bytes);
    }

    pub fn contains(&self, key: &FrameKey) -> bool {
        self.frames.contains_key(key)
    }

    /// The frame, marked as just used.
    pub fn get(&mut self, key: &FrameKey) -> Option<Arc<ColorImage>> {
        self.clock += 1;
        let clock = self.clock;
        self.frames.get_mut(key).map(|(image, used)| {
            *used = clock;
            image.clone()
        })
    }

    /// Stores a frame, evicting the least recently used ones to stay within the budget. A frame
    /// larger than the whole budget is not kept.
    pub fn insert(&mut self, key: FrameKey, image: Arc<ColorImage>) {
        let size = bytes_of(&image);
        if size > self.budget_bytes {
            return;
        }
        if let Some((old, _)) = self.frames.remove(&key) {
            self.used_bytes -= bytes_of(&old);
        }
        self.evict_to(self.budget_bytes - size);
        self.clock += 1;
        self.used_bytes += size;
        self.frames.insert(key, (image, self.clock));
    }

    fn evict_to(&mut self, max_bytes: usize) {
        while self.used_bytes > max_bytes {
            let Some(oldest) = self.frames.iter().min_by_key(|(_, (_, used))| *used).map(|(k, _)| k.clone()) else {
                break;
            };
            if let Some((image, _)) = self.frames.remove(&oldest) {
                self.used_bytes -= bytes_of(&image);
            }
        }
    }

    /// Forgets every frame of a source.
    pub fn remove_source(&mut self, source: &str) {
        let keys: Vec<FrameKey> = self.frames.keys().filter(|k| k.source == source).cloned().collect();
        for k in keys {
            if let Some((image, _)) = self.frames.remove(&k) {
                self.used_bytes -= bytes_of(&image);
            }
        }
    }

    pub fn len(&self) -> usize {
        self.frames.len()
    }

    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }

    pub fn used_bytes(&self) -> usize {
        self.used_bytes
    }
}
