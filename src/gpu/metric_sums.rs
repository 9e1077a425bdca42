//! The metric sums of a GPU simulation's state: the two phases of
//! [`crate::gpu::metrics`]'s passes (trees 0-2; then the sort, the gaps and
//! the counters), dispatched and read back.
//!
//! In 3-D the trees carry the threats' `z` sums and DRUR counts the cone
//! (the header's `threat_sums` and `in_drur`); Psi_angular's sums are the
//! counts of each class's directions in the Leopardi equal-area partition of
//! the sphere into `M_k = max(1, round(n_k / 4))` regions
//! ([`crate::metrics::angular_regions`], [`crate::gpu::metrics::partition_bands`]): `gap_dev2[k] = sum_b (c_b - n_k /
//! M_k)^2` ([`dev2_of_counts`]). The host uploads each class's partition
//! (its bands, their boundaries and sectors' edges, from [`Sphere`]) and
//! `metrics_regions` counts with [`Sphere::bin`]'s band and sector test, in
//! the same f32 operations, so the counts equal the CPU's; they come back
//! with the counters (no further wait).

use crate::cpu::dimension::Model;

use crate::error::Result;
use crate::gpu::metrics::{GpuMetricCounters, GpuMetrics, COUNTER_BYTES, SEGMENTS_PER_MEMBER};
use crate::gpu::sim::GpuSim;
use crate::metrics::MetricSums;

/// The centre of a member's threats from its sums, in `dim` components (the
/// rest 0; in 2-D the bits of [`crate::metrics::threat_centre`]).
fn threat_centre_of(s: &MetricSums, n_threat: usize, dim: usize) -> Option<[f32; 3]> {
    (n_threat > 0)
        .then(|| std::array::from_fn(|i| if i < dim { (s.threat_sum_pos[i] / n_threat as f64) as f32 } else { 0.0 }))
}

impl<V: Model> GpuSim<V> {
    /// The metric sums of the current state of every member, reduced on the GPU.
    pub fn metric_sums(&mut self) -> Result<&[MetricSums]> {
        if self.metrics.is_none() {
            self.metrics =
                Some(GpuMetrics::new(&self.ctx, &self.buf, &self.members, self.mode, self.len(), Self::DIM)?);
        }
        // The Steps hold the leaders of the state (after the last step).
        self.write_steps(&vec![crate::analysis::ThreatAnalysis::default(); self.members.len()]);
        self.metric_trees()?;
        self.metric_gaps_and_counts()?;
        Ok(&self.sums)
    }

    /// Phase 1: trees 0-2 (per-class sums of r and r^2, the threats' sums) into `self.sums`.
    fn metric_trees(&mut self) -> Result<()> {
        let gm = self.metrics.as_ref().expect("created by metric_sums");
        let ctx = &self.ctx;
        let k = self.members.len();
        ctx.queue.write_buffer(&gm.views, 0, bytemuck::cast_slice(&gm.base));
        let mut enc = ctx.device.create_command_encoder(&Default::default());
        enc.clear_buffer(&gm.counters, 0, None);
        self.dispatch(&mut enc, &gm.agents);
        for l in &gm.levels_n {
            self.dispatch(&mut enc, l);
        }
        let kb = 16 * k as u64;
        for t in 0..3u64 {
            enc.copy_buffer_to_buffer(&gm.partials, 16 * (t * gm.stride + gm.final_n), &gm.out, t * kb, kb);
        }
        self.submit(enc);
        let t: Vec<[f32; 4]> = bytemuck::cast_slice(&ctx.read(&gm.out, 0, 3 * kb)?).to_vec();
        for (m, s) in self.sums.iter_mut().enumerate() {
            let (t0, t1, t2) = (t[m], t[k + m], t[2 * k + m]);
            // The header's threat_sums: 2-D (p, v) in tree 2; 3-D (p, v.x) in
            // tree 2 and v.y, v.z in lane 3 of trees 0 and 1.
            let (pos, vel) = if V::DIM == 2 {
                ([t2[0] as f64, t2[1] as f64, 0.0], [t2[2] as f64, t2[3] as f64, 0.0])
            } else {
                ([t2[0] as f64, t2[1] as f64, t2[2] as f64], [t2[3] as f64, t0[3] as f64, t1[3] as f64])
            };
            *s = MetricSums {
                sum_r: std::array::from_fn(|c| t0[c] as f64),
                sum_r2: std::array::from_fn(|c| t1[c] as f64),
                threat_sum_pos: pos,
                threat_sum_vel: vel,
                ..Default::default()
            };
        }
        Ok(())
    }

    /// Phase 2, which needs each threat group's centre (for DRUR) from phase 1:
    /// the sort keys and DRUR count, the sort, tree 3 (the gaps), the counters.
    fn metric_gaps_and_counts(&mut self) -> Result<()> {
        let gm = self.metrics.as_ref().expect("created by metric_sums");
        let ctx = &self.ctx;
        let k = self.members.len();
        let kb = 16 * k as u64;
        let mut views = gm.base.clone();
        for ((v, s), mb) in views.iter_mut().zip(&self.sums).zip(&self.members) {
            if let Some(c) = threat_centre_of(s, mb.range.n_threat(), V::DIM) {
                let q = mb.leaders.q_d;
                if (0..V::DIM).any(|i| c[i] != q.component(i)) {
                    v.centre = c;
                    v.has_centre = 1;
                }
            }
        }
        ctx.queue.write_buffer(&gm.views, 0, bytemuck::cast_slice(&views));
        let mut enc = ctx.device.create_command_encoder(&Default::default());
        self.dispatch(&mut enc, &gm.keys);
        // The sorted azimuths' gaps are the plane's Psi_angular (3-D: the regions' counts).
        if gm.n_def_all > 0 && V::DIM == 2 {
            gm.sort.encode(|b| self.dispatch(&mut enc, b));
            self.dispatch(&mut enc, &gm.gaps);
            for l in &gm.levels_d {
                self.dispatch(&mut enc, l);
            }
            enc.copy_buffer_to_buffer(&gm.partials, 16 * gm.final_d, &gm.out, 3 * kb, kb);
        }
        let count_bytes = COUNTER_BYTES * k as u64;
        let region_bytes = gm.regions.as_ref().map_or(0, |r| 4 * r.n as u64);
        if let Some(r) = gm.regions.as_ref().filter(|_| gm.n_def_all > 0) {
            enc.clear_buffer(&r.count, 0, None);
            self.dispatch(&mut enc, &r.pass);
            enc.copy_buffer_to_buffer(&r.count, 0, &gm.out, 4 * kb + count_bytes, region_bytes);
        }
        enc.copy_buffer_to_buffer(&gm.counters, 0, &gm.out, 4 * kb, count_bytes);
        self.submit(enc);
        let raw = ctx.read(&gm.out, 3 * kb, kb + count_bytes + region_bytes)?;
        let (gaps, rest) = raw.split_at(kb as usize);
        let (counts, regions) = rest.split_at(count_bytes as usize);
        let regions: Vec<u32> = bytemuck::pod_collect_to_vec(regions);
        let gaps: &[[f32; 4]] = bytemuck::cast_slice(gaps);
        let counts: &[GpuMetricCounters] = bytemuck::cast_slice(counts);
        for (m, s) in self.sums.iter_mut().enumerate() {
            if self.members[m].range.n_defense > 0 && V::DIM == 2 {
                s.gap_dev2 = std::array::from_fn(|c| gaps[m][c] as f64);
            }
            let r = &counts[m];
            s.in_band = r.in_band;
            s.in_strict = r.in_strict;
            s.core = r.core;
            s.n_barrier = r.n_barrier;
            s.drur_count = r.drur;
            s.non_finite = r.non_finite;
            s.group_core = r.group_core;
            if let Some(rg) = &gm.regions {
                // Psi_angular's region counts of each class (its slice of `regions`).
                let mb = &self.members[m];
                s.gap_dev2 = std::array::from_fn(|c| {
                    let [_, _, first, n] = rg.class[SEGMENTS_PER_MEMBER * m + c];
                    let n_k = mb.sc.defense.counts[c] as usize;
                    if n_k == 0 {
                        0.0
                    } else {
                        dev2_of_counts(&regions[first as usize..(first + n) as usize], n_k)
                    }
                });
            }
        }
        Ok(())
    }
}

/// Psi_angular's sum of one class in 3-D from its region counts `counts`
/// (region order) of `n_k` agents: `sum_b (c_b - n_k / M_k)^2` (f64).
pub fn dev2_of_counts(counts: &[u32], n_k: usize) -> f64 {
    let mean = n_k as f64 / counts.len() as f64;
    counts.iter().map(|&c| (c as f64 - mean) * (c as f64 - mean)).sum()
}
