//! The static memory plan: pooled tensors share buffers when their lifetimes (op index
//! ranges, inclusive) do not overlap.
//!
//! Greedy by size, largest first: each tensor goes into the smallest existing buffer that is
//! free over its whole lifetime, else it opens a new buffer of its own size. Because tensors
//! arrive largest first, a buffer's size is that of its first tensor and never grows. Each
//! tensor sits at offset 0 of its buffer, so every kernel still binds whole buffers and
//! passes element offsets (storage-binding offsets would need 256-byte alignment), and no
//! buffer is bigger than the biggest single tensor (the device's binding-size limit applies
//! per tensor, not to the sum).
use super::graph::{Graph, Role};
use std::collections::BTreeMap;

#[derive(Clone, Debug)]
pub struct Plan {
    /// Size of each pooled buffer in bytes.
    pub buffers: Vec<u64>,
    /// For each logical tensor: its pooled buffer (None for dedicated or unused tensors).
    pub assign: Vec<Option<usize>>,
    /// Bytes all pooled tensors would take without reuse.
    pub bytes_without_reuse: u64,
    /// Bytes of the pooled buffers.
    pub bytes_with_reuse: u64,
}

impl Plan {
    /// The plan for `g` with `elem_bytes` per element (4 for f32 storage, 2 for f16).
    pub fn new(g: &Graph, elem_bytes: u64) -> Plan {
        let bytes = |t: usize| g.tensors[t].elements() * elem_bytes;
        let life = g.lifetimes();
        let mut order: Vec<usize> =
            (0..g.tensors.len()).filter(|&i| g.tensors[i].role == Role::Pooled && life[i].is_some()).collect();
        // Largest first; ties by first use so the plan is deterministic.
        order.sort_by_key(|&i| (std::cmp::Reverse(bytes(i)), life[i].unwrap().0));
        let mut buffers: Vec<u64> = Vec::new();
        // Per buffer, the disjoint lifetimes it holds, start → end: whether [a, z] is free is
        // one look-up (the last lifetime starting at or before z must end before a), not a
        // scan of every tensor placed so far, which made long models quadratic.
        let mut busy: Vec<BTreeMap<usize, usize>> = Vec::new();
        let mut assign = vec![None; g.tensors.len()];
        for &t in &order {
            let (a, z) = life[t].unwrap();
            let free = |b: usize| busy[b].range(..=z).next_back().is_none_or(|(_, &e)| e < a);
            let best = (0..buffers.len()).filter(|&b| free(b)).min_by_key(|&b| (buffers[b], b));
            let b = match best {
                Some(b) => b,
                None => {
                    buffers.push(bytes(t));
                    busy.push(BTreeMap::new());
                    buffers.len() - 1
                }
            };
            busy[b].insert(a, z);
            assign[t] = Some(b);
        }
        let bytes_without_reuse = order.iter().map(|&t| bytes(t)).sum();
        let bytes_with_reuse = buffers.iter().sum();
        Plan { buffers, assign, bytes_without_reuse, bytes_with_reuse }
    }

    /// Check the plan: no two tensors sharing a buffer are alive at the same op, and each
    /// fits its buffer at `elem_bytes` per element.
    pub fn verify(&self, g: &Graph, elem_bytes: u64) -> Result<(), String> {
        let life = g.lifetimes();
        for i in 0..g.tensors.len() {
            for j in i + 1..g.tensors.len() {
                if let (Some(bi), Some(bj), Some((a1, z1)), Some((a2, z2))) =
                    (self.assign[i], self.assign[j], life[i], life[j])
                {
                    if bi == bj && !(z1 < a2 || z2 < a1) {
                        return Err(format!(
                            "{} and {} overlap in buffer {bi}",
                            g.tensors[i].label, g.tensors[j].label
                        ));
                    }
                }
            }
            if let Some(b) = self.assign[i] {
                if self.buffers[b] < g.tensors[i].elements() * elem_bytes {
                    return Err(format!("{} does not fit buffer {b}", g.tensors[i].label));
                }
            }
        }
        Ok(())
    }
}
