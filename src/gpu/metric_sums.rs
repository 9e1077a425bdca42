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
//!
//! The DRUR test needs each threat group's centre, the mean of tree 2's sum:
//! `metrics_centre` divides on the GPU (the host's f64 division rounded to
//! f32 is the correctly rounded f32 quotient, which f32 division on lavapipe
//! gives; the count, below 2^24, is exact), so both phases are one
//! submission and one wait. The host read tree 2 first before issue 23.

use crate::cpu::dimension::Model;

use crate::error::Result;
use crate::gpu::metrics::{GpuMetricCounters, GpuMetrics, COUNTER_BYTES, SEGMENTS_PER_MEMBER};
use crate::gpu::sim::GpuSim;
use crate::metrics::MetricSums;

impl<V: Model> GpuSim<V> {
    /// The metric sums of the current state of every member, reduced on the
    /// GPU: one submission and one wait. With the look-ahead on
    /// ([`crate::gpu::ahead`]), the next step's passes before its host stage
    /// run in the same submission and its readback comes back in the same
    /// map, so that step waits no more.
    pub fn metric_sums(&mut self) -> Result<&[MetricSums]> {
        // The sums are of the state after the last step, not of a look-ahead.
        self.settle()?;
        if self.metrics.is_none() {
            self.metrics =
                Some(GpuMetrics::new(&self.ctx, &self.buf, &self.members, self.mode, self.len(), Self::DIM)?);
        }
        // The Steps hold the leaders of the state (after the last step); the
        // next step's first half reads the same values (its analyses are not
        // made yet).
        self.write_steps(&vec![crate::analysis::ThreatAnalysis::default(); self.members.len()]);
        let ahead = self.plan_ahead()?;
        let mut enc = self.ctx.device.create_command_encoder(&Default::default());
        let bytes = self.record_metrics(&mut enc);
        if let Some((cond, host)) = &ahead {
            self.record_ahead(&mut enc, cond, *host)?;
        }
        self.ctx.queue.submit([enc.finish()]);
        let gm = self.metrics.as_ref().expect("created above");
        if ahead.is_some() {
            let raw = self.ctx.read_many(&[(&gm.out, 0, bytes), (&self.buf.readback, 0, self.readback_bytes())])?;
            let rb = self.parse_readback(&raw[1])?;
            self.keep_ahead(rb);
            self.parse_metrics(&raw[0]);
        } else {
            let raw = self.ctx.read(&gm.out, 0, bytes)?;
            self.parse_metrics(&raw);
        }
        Ok(&self.sums)
    }

    /// Records the metric passes into `enc`: trees 0-2 (per-class sums of r
    /// and r^2, the threats' sums); each member's DRUR centre from tree 2
    /// (`metrics_centre`, on the GPU, so no wait comes between); the sort keys
    /// and DRUR count, the sort, tree 3 (the gaps), the region counts (3-D)
    /// and the counters, all copied into `out`. Returns the bytes to read.
    fn record_metrics(&self, enc: &mut wgpu::CommandEncoder) -> u64 {
        let gm = self.metrics.as_ref().expect("created by metric_sums");
        let k = self.members.len();
        let kb = 16 * k as u64;
        self.ctx.queue.write_buffer(&gm.views, 0, bytemuck::cast_slice(&gm.base));
        enc.clear_buffer(&gm.counters, 0, None);
        self.dispatch(enc, &gm.agents);
        for l in &gm.levels_n {
            self.dispatch(enc, l);
        }
        for t in 0..3u64 {
            enc.copy_buffer_to_buffer(&gm.partials, 16 * (t * gm.stride + gm.final_n), &gm.out, t * kb, kb);
        }
        self.dispatch(enc, &gm.centre);
        self.dispatch(enc, &gm.keys);
        // The sorted azimuths' gaps are the plane's Psi_angular (3-D: the regions' counts).
        if gm.n_def_all > 0 && V::DIM == 2 {
            gm.sort.encode(|b| self.dispatch(enc, b));
            self.dispatch(enc, &gm.gaps);
            for l in &gm.levels_d {
                self.dispatch(enc, l);
            }
            enc.copy_buffer_to_buffer(&gm.partials, 16 * gm.final_d, &gm.out, 3 * kb, kb);
        }
        let count_bytes = COUNTER_BYTES * k as u64;
        let region_bytes = gm.regions.as_ref().map_or(0, |r| 4 * r.n as u64);
        if let Some(r) = gm.regions.as_ref().filter(|_| gm.n_def_all > 0) {
            enc.clear_buffer(&r.count, 0, None);
            self.dispatch(enc, &r.pass);
            enc.copy_buffer_to_buffer(&r.count, 0, &gm.out, 4 * kb + count_bytes, region_bytes);
        }
        enc.copy_buffer_to_buffer(&gm.counters, 0, &gm.out, 4 * kb, count_bytes);
        4 * kb + count_bytes + region_bytes
    }

    /// The members' sums from the bytes `raw` of `out` that
    /// [`GpuSim::record_metrics`] filled, into `self.sums`.
    fn parse_metrics(&mut self, raw: &[u8]) {
        let gm = self.metrics.as_ref().expect("created by metric_sums");
        let k = self.members.len();
        let kb = 16 * k;
        let count_bytes = COUNTER_BYTES as usize * k;
        // Collected (not cast) so that no alignment of `raw` is assumed.
        let t: Vec<[f32; 4]> = bytemuck::pod_collect_to_vec(&raw[..3 * kb]);
        let gaps: Vec<[f32; 4]> = bytemuck::pod_collect_to_vec(&raw[3 * kb..4 * kb]);
        let counts: Vec<GpuMetricCounters> = bytemuck::pod_collect_to_vec(&raw[4 * kb..4 * kb + count_bytes]);
        let regions: Vec<u32> = bytemuck::pod_collect_to_vec(&raw[4 * kb + count_bytes..]);
        for (m, s) in self.sums.iter_mut().enumerate() {
            let (t0, t1, t2) = (t[m], t[k + m], t[2 * k + m]);
            // The header's threat_sums: 2-D (p, v) in tree 2; 3-D (p, v.x) in
            // tree 2 and v.y, v.z in lane 3 of trees 0 and 1.
            let (pos, vel) = if V::DIM == 2 {
                ([t2[0] as f64, t2[1] as f64, 0.0], [t2[2] as f64, t2[3] as f64, 0.0])
            } else {
                ([t2[0] as f64, t2[1] as f64, t2[2] as f64], [t2[3] as f64, t0[3] as f64, t1[3] as f64])
            };
            let mb = &self.members[m];
            let r = &counts[m];
            *s = MetricSums {
                sum_r: std::array::from_fn(|c| t0[c] as f64),
                sum_r2: std::array::from_fn(|c| t1[c] as f64),
                threat_sum_pos: pos,
                threat_sum_vel: vel,
                in_band: r.in_band,
                in_strict: r.in_strict,
                core: r.core,
                n_barrier: r.n_barrier,
                drur_count: r.drur,
                non_finite: r.non_finite,
                group_core: r.group_core,
                ..Default::default()
            };
            if mb.range.n_defense > 0 && V::DIM == 2 {
                s.gap_dev2 = std::array::from_fn(|c| gaps[m][c] as f64);
            }
            if let Some(rg) = &gm.regions {
                // Psi_angular's region counts of each class (its slice of `regions`).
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
    }
}

/// Psi_angular's sum of one class in 3-D from its region counts `counts`
/// (region order) of `n_k` agents: `sum_b (c_b - n_k / M_k)^2` (f64).
pub fn dev2_of_counts(counts: &[u32], n_k: usize) -> f64 {
    let mean = n_k as f64 / counts.len() as f64;
    counts.iter().map(|&c| (c as f64 - mean) * (c as f64 - mean)).sum()
}
