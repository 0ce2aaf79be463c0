//! The gather of dense reconstruction: one hierarchy walk for a block's time cell, whose
//! candidates serve every location inside.
//!
//! The walk's candidates are binned by slope and position once for all the time cell's
//! locations ([`ShearedList`]), each of which reads only the bins near it, and each (tile,
//! cell) group of locations gets a conservative list of the few the bins leave out
//! ([`Candidates`]), which each of its locations scans with a few vector operations per
//! candidate. The walk reaches [`LIST_REACH`] times the base radius, so that a location's
//! first regather reads the same bins; larger regathers walk the hierarchy.

use super::lists::{Candidates, CurvedCandidates, LinearCandidates, ModelList};
use super::sheared::ShearedList;
use super::{gather_point, Gather, Hit, Location};
use crate::recon::hierarchy::{Hierarchy, QueryBox};

/// The walks and bins serve gathers up to this multiple of the base radius:
/// the first regather of a location, at the doubled radius, reads them too instead of
/// walking the hierarchy (the walks reach a little further, the bins are read as before).
pub const LIST_REACH: f32 = 2.0;

/// The candidates of one time cell of a block, reused from cell to cell (per-thread
/// working memory).
#[derive(Default)]
pub struct TimeCellLists {
    models: ModelList,
    /// The candidates the bins leave out.
    rest: ModelList,
    sheared: ShearedList<LinearCandidates>,
    sheared_curved: ShearedList<CurvedCandidates>,
    /// The list of a (tile, cell) group at the base radius.
    candidates: Candidates,
    /// The list of a (tile, cell) group for its locations' regathers.
    wide: Candidates,
}

impl TimeCellLists {
    /// Walks `hierarchy` once for `reach` (every location of the time cell, at
    /// [`LIST_REACH`] times the base radius) and bins its candidates.
    pub fn fill(&mut self, hierarchy: &Hierarchy, reach: &QueryBox) {
        self.models.fill(hierarchy, reach);
        self.rest.clear();
        let samples = hierarchy.samples();
        self.sheared
            .fill(&self.models, samples, reach, &mut self.rest);
        self.sheared_curved
            .fill(&self.models, samples, reach, &mut self.rest);
        self.rest.pad();
    }

    /// The gather of the locations of one (tile, cell) group inside the time cell, at base
    /// radius `radius`: `base` and `wide` are the hierarchy queries covering all of them at
    /// `radius` and at [`LIST_REACH`] times it.
    pub fn cell<'a>(
        &'a mut self,
        hierarchy: &'a Hierarchy,
        coc: (f32, f32),
        radius: f32,
        base: &QueryBox,
        wide: QueryBox,
    ) -> CellGather<'a> {
        self.candidates.fill(&self.rest, hierarchy, coc, base);
        CellGather {
            lists: self,
            hierarchy,
            coc,
            radius,
            wide,
            wide_filled: false,
            scanned: 0,
        }
    }
}

/// The [`Gather`] of one (tile, cell) group of locations: its list and the time cell's bins
/// up to [`LIST_REACH`] times the base radius (the list for regathers made at the first
/// one), the hierarchy beyond.
pub struct CellGather<'a> {
    lists: &'a mut TimeCellLists,
    hierarchy: &'a Hierarchy,
    coc: (f32, f32),
    radius: f32,
    wide: QueryBox,
    wide_filled: bool,
    scanned: u64,
}

impl CellGather<'_> {
    /// Candidates in the group's list at the base radius.
    pub fn listed(&self) -> usize {
        self.lists.candidates.len()
    }

    /// Candidates the bins handed to gathers at the base radius since the last call.
    pub fn take_scanned(&mut self) -> u64 {
        std::mem::take(&mut self.scanned)
    }
}

impl Gather for CellGather<'_> {
    #[inline(always)]
    fn gather(&mut self, q: &Location, radius: f32, hits: &mut Vec<Hit>) {
        let (hierarchy, coc) = (self.hierarchy, self.coc);
        if radius > LIST_REACH * self.radius {
            return gather_point(hierarchy, coc, q, radius, hits);
        }
        let TimeCellLists {
            rest,
            sheared,
            sheared_curved,
            candidates,
            wide,
            ..
        } = &mut *self.lists;
        let list = if radius <= self.radius {
            candidates
        } else {
            if !self.wide_filled {
                wide.fill(rest, hierarchy, coc, &self.wide);
                self.wide_filled = true;
            }
            wide
        };
        list.gather(hierarchy, coc, q, radius, hits);
        let binned = sheared.gather(hierarchy, coc, q, radius, hits)
            + sheared_curved.gather(hierarchy, coc, q, radius, hits);
        if radius <= self.radius {
            self.scanned += binned as u64;
        }
    }
}
