//! Query → reference matching by mean absolute difference (the reference's "SAD" / dim):
//! distances to every reference, top-1, top-k, batched queries sharing one pass over the
//! database, a u8-quantised path, and the f64 parity distance matrix.

use crate::simd::Isa;
use crate::vpr::aligned::AlignedBuf;
use crate::vpr::database::{Database, QuantizedDatabase, sum_of};
use crate::vpr::kernels::Kernels;

/// Queries handled per pass over the database by the batched functions.
pub const BATCH: usize = 8;
/// References per block of the batched pass (the next block's chunk is prefetched while this
/// block's is compared).
const REF_BLOCK: usize = 4;
/// Values per chunk of the batched f32 pass: 1,024 f32 = 4 KiB per row, so the eight query
/// chunks (32 KiB) and the block's (16 KiB) fit the 48 KiB L1 of this machine's cores. 512 was
/// ~8 % slower (the per-call reductions weigh more); larger chunks measured the same.
const CHUNK: usize = 1024;
/// Bytes per chunk of the batched u8 pass: more than a seed-mode segment, so each row segment is
/// one kernel call. Smaller chunks (1–2 KiB, all in L1) measured 20–30 % slower: the sixteen
/// vector reductions per call cost more than reading the queries from L2.
const CHUNK_U8: usize = 8192;

/// One reference and its distance to a query.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Match {
    /// Reference index in the database.
    pub reference: usize,
    /// Mean absolute difference.
    pub distance: f32,
}

/// A query or output has the wrong size.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum MatchError {
    /// The query length differs from the database's descriptor length.
    #[error("query {query} has {got} values, the database holds {expected}-value descriptors")]
    QueryLength {
        /// Index of the query in the call.
        query: usize,
        /// Its length.
        got: usize,
        /// The database's descriptor length.
        expected: usize,
    },
    /// The output slice is too short.
    #[error("distance output holds {got} values, {needed} needed")]
    ShortOutput {
        /// Values given.
        got: usize,
        /// Values needed.
        needed: usize,
    },
    /// Reference and query descriptor sets disagree on the descriptor length.
    #[error("descriptor length mismatch: {what}")]
    Shape {
        /// What disagrees.
        what: String,
    },
    /// The distance matrix would have more entries than [`MAX_DISTANCE_ENTRIES`].
    #[error(
        "{n_ref} references × {n_query} queries exceed the distance-matrix limit of \
         {MAX_DISTANCE_ENTRIES} entries"
    )]
    TooLarge {
        /// Reference descriptors.
        n_ref: usize,
        /// Query descriptors.
        n_query: usize,
    },
}

/// Most entries of a [`distance_matrix_f64`] result (2²⁷ = 134,217,728 f64 values, 1 GiB).
/// Two traversals of a few thousand places each need tens of millions; the bound stops a pair of
/// small files with many short descriptors from demanding more memory than the machine has.
pub const MAX_DISTANCE_ENTRIES: usize = 1 << 27;

/// Matches queries against a [`Database`] with pre-allocated scratch (no allocation once the
/// scratch has grown to the database size).
#[derive(Debug, Clone)]
pub struct Matcher {
    kernels: Kernels,
    queries: AlignedBuf<f32>,
    qqueries: AlignedBuf<u8>,
    scores: Vec<f32>,
}

impl Default for Matcher {
    /// [`Matcher::new`].
    fn default() -> Self {
        Self::new()
    }
}

impl Matcher {
    /// A matcher running the default kernels ([`Kernels::detect`]: the fastest of this CPU, or
    /// the `FASTSLOW_ISA` choice capped at it).
    pub fn new() -> Self {
        Self::with_kernels(Kernels::detect())
    }

    /// A matcher running the kernels of `isa` (for tests and benchmarks; see
    /// [`Kernels::new`]).
    pub fn with_isa(isa: Isa) -> Self {
        Self::with_kernels(Kernels::new(isa))
    }

    /// A matcher running `kernels`.
    pub(crate) fn with_kernels(kernels: Kernels) -> Self {
        Self {
            kernels,
            queries: AlignedBuf::default(),
            qqueries: AlignedBuf::default(),
            scores: Vec::new(),
        }
    }

    /// The kernels in use.
    pub fn kernels(&self) -> Kernels {
        self.kernels
    }

    fn check(dim: usize, queries: &[&[f32]], out: usize, needed: usize) -> Result<(), MatchError> {
        if let Some((i, q)) = queries.iter().enumerate().find(|(_, q)| q.len() != dim) {
            return Err(MatchError::QueryLength {
                query: i,
                got: q.len(),
                expected: dim,
            });
        }
        if out < needed {
            return Err(MatchError::ShortOutput { got: out, needed });
        }
        Ok(())
    }

    /// Copies `queries` (≤ BATCH) into zero-padded aligned rows of `stride` values.
    fn stage(&mut self, queries: &[&[f32]], stride: usize) {
        self.queries.resize(BATCH * stride);
        let buf = self.queries.as_mut_slice();
        for (dst, q) in buf.chunks_exact_mut(stride).zip(queries) {
            dst[..q.len()].copy_from_slice(q);
            dst[q.len()..].fill(0.0);
        }
    }

    /// Distance from `query` to every reference: `out[r]` = mean |ref_r − query|.
    pub fn distances(
        &mut self,
        db: &Database,
        query: &[f32],
        out: &mut [f32],
    ) -> Result<(), MatchError> {
        Self::check(db.dim(), &[query], out.len(), db.len())?;
        let stride = db.stride();
        self.stage(&[query], stride);
        let q = &self.queries.as_slice()[..stride];
        let inv = db.dim() as f32;
        for (o, r) in out.iter_mut().zip(db.as_slice().chunks_exact(stride)) {
            *o = self.kernels.sad_f32(r, q) / inv;
        }
        Ok(())
    }

    /// Distances from up to any number of queries, [`BATCH`] per pass over the database:
    /// `out[q · db.len() + r]`. Each pass streams blocks of references once and compares every
    /// 4 KiB chunk against all queries of the batch while it is in L1, prefetching the same
    /// chunk of the next block meanwhile.
    ///
    /// The pass computes Σ min(ref, query) rather than Σ |ref − query| (two vector
    /// instructions per element pair instead of three) and recovers the SAD as
    /// Σref + Σquery − 2 Σmin, with the row sums in f64 (see
    /// [`Kernels::min_sum_f32_x8_prefetch`]). The result agrees with [`Matcher::distances`] to
    /// f32 rounding of sums of magnitude Σ|ref| + Σ|query|; it is clamped at zero.
    pub fn distances_batch(
        &mut self,
        db: &Database,
        queries: &[&[f32]],
        out: &mut [f32],
    ) -> Result<(), MatchError> {
        let n = db.len();
        Self::check(db.dim(), queries, out.len(), n * queries.len())?;
        let (stride, dim) = (db.stride(), db.dim() as f64);
        for (g, group) in queries.chunks(BATCH).enumerate() {
            self.stage(group, stride);
            let qs = self.queries.as_slice();
            let q = |i: usize| &qs[i * stride..(i + 1) * stride];
            let mut q_sums = [0.0f64; BATCH];
            for (s, query) in q_sums.iter_mut().zip(group) {
                *s = sum_of(query);
            }
            let base = g * BATCH * n;
            // Unused lanes of a partial batch repeat query 0; their sums are dropped.
            let pick = |j: usize| if j < group.len() { j } else { 0 };
            let all = db.as_slice();
            for (b, block) in all.chunks(REF_BLOCK * stride).enumerate() {
                let next = all.get((b + 1) * REF_BLOCK * stride..).unwrap_or(&[]);
                let mut mins = [[0.0f32; BATCH]; REF_BLOCK];
                for c in (0..stride).step_by(CHUNK) {
                    let end = (c + CHUNK).min(stride);
                    let qc: [&[f32]; BATCH] = std::array::from_fn(|j| &q(pick(j))[c..end]);
                    let k = self.kernels;
                    add_chunk_sums(
                        Rows {
                            block,
                            next,
                            stride,
                        },
                        c..end,
                        qc,
                        &mut mins,
                        |r, q, nx| k.min_sum_f32_2x8_prefetch(r, q, nx),
                        |r, q, nx| k.min_sum_f32_x8_prefetch(r, q, nx),
                    );
                }
                for (i, mins) in mins.iter().enumerate().take(block.len() / stride) {
                    let r = b * REF_BLOCK + i;
                    let r_sum = db.row_sum(r).unwrap_or(0.0);
                    for (j, (&m, &q_sum)) in mins.iter().zip(&q_sums).enumerate().take(group.len())
                    {
                        let sad = r_sum + q_sum - 2.0 * f64::from(m);
                        out[base + j * n + r] = (sad.max(0.0) / dim) as f32;
                    }
                }
            }
        }
        Ok(())
    }

    /// [`distance_matrix_f64`] on this matcher's kernels.
    pub fn distance_matrix_f64(
        &self,
        refs: &[f64],
        queries: &[f64],
        dim: usize,
    ) -> Result<DistanceMatrix, MatchError> {
        distance_matrix_on(self.kernels, refs, queries, dim)
    }

    /// Quantises queries into zero-padded u8 rows with this matcher's kernel.
    fn stage_u8(&mut self, db: &QuantizedDatabase, queries: &[&[f32]]) {
        let stride = db.stride();
        self.qqueries.resize(BATCH * stride);
        let (quantizer, kernels) = (db.quantizer(), self.kernels);
        for (dst, q) in self
            .qqueries
            .as_mut_slice()
            .chunks_exact_mut(stride)
            .zip(queries)
        {
            quantizer.quantize_on(kernels, q, dst);
            dst[q.len()..].fill(0);
        }
    }

    /// Distance estimates on the u8-quantised database: SAD of codes / (scale · dim).
    pub fn distances_quantized(
        &mut self,
        db: &QuantizedDatabase,
        query: &[f32],
        out: &mut [f32],
    ) -> Result<(), MatchError> {
        Self::check(db.dim(), &[query], out.len(), db.len())?;
        self.stage_u8(db, &[query]);
        let stride = db.stride();
        let q = &self.qqueries.as_slice()[..stride];
        let split = split_of(db);
        let (scale, dim) = (db.quantizer().scale, db.dim() as f32);
        for (o, r) in out.iter_mut().zip(db.as_slice().chunks_exact(stride)) {
            let z = self.kernels.sad_u8(&r[..split], &q[..split]);
            let raw = self.kernels.sad_u8(&r[split..], &q[split..]);
            *o = (z as f32 / scale + raw as f32) / dim;
        }
        Ok(())
    }

    /// Batched [`Matcher::distances_quantized`]: `out[q · db.len() + r]`, [`BATCH`] queries per
    /// pass. Each pass streams blocks of references once; every row segment of a block (up to
    /// 8 KiB) is compared against all queries of the batch, two rows at a time (each query vector loaded
    /// once per two comparisons), and the same chunk of the next block is prefetched meanwhile.
    pub fn distances_batch_quantized(
        &mut self,
        db: &QuantizedDatabase,
        queries: &[&[f32]],
        out: &mut [f32],
    ) -> Result<(), MatchError> {
        let n = db.len();
        Self::check(db.dim(), queries, out.len(), n * queries.len())?;
        let stride = db.stride();
        let split = split_of(db);
        let (scale, dim) = (db.quantizer().scale, db.dim() as f32);
        for (g, group) in queries.chunks(BATCH).enumerate() {
            self.stage_u8(db, group);
            let qs = self.qqueries.as_slice();
            let q = |i: usize| &qs[i * stride..(i + 1) * stride];
            let base = g * BATCH * n;
            // Unused lanes of a partial batch repeat query 0; their sums are dropped.
            let pick = |j: usize| if j < group.len() { j } else { 0 };
            let all = db.as_slice();
            for (b, block) in all.chunks(REF_BLOCK * stride).enumerate() {
                let next = all.get((b + 1) * REF_BLOCK * stride..).unwrap_or(&[]);
                // [segment][reference][query]: segment 0 the scaled codes, 1 the raw border.
                let mut acc = [[[0u64; BATCH]; REF_BLOCK]; 2];
                for (seg, (lo, hi)) in [(0, split), (split, stride)].into_iter().enumerate() {
                    for c in (lo..hi).step_by(CHUNK_U8) {
                        let end = (c + CHUNK_U8).min(hi);
                        let qc: [&[u8]; BATCH] = std::array::from_fn(|j| &q(pick(j))[c..end]);
                        let k = self.kernels;
                        add_chunk_sums(
                            Rows {
                                block,
                                next,
                                stride,
                            },
                            c..end,
                            qc,
                            &mut acc[seg],
                            |r, q, nx| k.sad_u8_2x8_prefetch(r, q, nx),
                            |r, q, nx| k.sad_u8_x8_prefetch(r, q, nx),
                        );
                    }
                }
                let [z, raw] = &acc;
                for (i, (z, raw)) in z.iter().zip(raw).enumerate().take(block.len() / stride) {
                    for j in 0..group.len() {
                        out[base + j * n + b * REF_BLOCK + i] =
                            (z[j] as f32 / scale + raw[j] as f32) / dim;
                    }
                }
            }
        }
        Ok(())
    }

    /// The closest reference (first on ties), or `None` for an empty database.
    pub fn top1(&mut self, db: &Database, query: &[f32]) -> Result<Option<Match>, MatchError> {
        let mut scores = std::mem::take(&mut self.scores);
        scores.resize(db.len(), 0.0);
        let r = self.distances(db, query, &mut scores);
        let best = top1_of(&scores);
        self.scores = scores;
        r.map(|()| best)
    }

    /// The `k` closest references, closest first, into `out` (cleared first).
    pub fn top_k(
        &mut self,
        db: &Database,
        query: &[f32],
        k: usize,
        out: &mut Vec<Match>,
    ) -> Result<(), MatchError> {
        let mut scores = std::mem::take(&mut self.scores);
        scores.resize(db.len(), 0.0);
        let r = self.distances(db, query, &mut scores);
        top_k_of(&scores, k, out);
        self.scores = scores;
        r
    }
}

/// A block of padded reference rows and the data after it (to prefetch).
struct Rows<'a, T> {
    block: &'a [T],
    next: &'a [T],
    stride: usize,
}

/// Adds the per-pair sums (SAD or Σmin) of columns `cols` of every row of `rows.block` against
/// the query chunks `qc` into `acc` (one entry per row). Rows go in pairs through `pair` (each query vector loaded
/// once per two comparisons); an odd last row goes through `one`. The same columns of the
/// following rows (`rows.next`) are prefetched meanwhile.
fn add_chunk_sums<T, S: Copy + std::ops::AddAssign>(
    rows: Rows<'_, T>,
    cols: std::ops::Range<usize>,
    qc: [&[T]; BATCH],
    acc: &mut [[S; BATCH]],
    pair: impl Fn([&[T]; 2], [&[T]; BATCH], [&[T]; 2]) -> [[S; BATCH]; 2],
    one: impl Fn(&[T], [&[T]; BATCH], &[T]) -> [S; BATCH],
) {
    let Rows {
        block,
        next,
        stride,
    } = rows;
    let (c, end) = (cols.start, cols.end);
    let ahead = |i: usize| next.get(i * stride + c..i * stride + end).unwrap_or(&[]);
    let add = |acc: &mut [S; BATCH], s: [S; BATCH]| {
        for (a, s) in acc.iter_mut().zip(s) {
            *a += s;
        }
    };
    for (p, (two, acc)) in block.chunks(2 * stride).zip(acc.chunks_mut(2)).enumerate() {
        let i = 2 * p;
        match (two.get(stride + c..stride + end), acc) {
            (Some(r1), [a0, a1]) => {
                let [s0, s1] = pair([&two[c..end], r1], qc, [ahead(i), ahead(i + 1)]);
                add(a0, s0);
                add(a1, s1);
            }
            (_, [a0, ..]) => add(a0, one(&two[c..end], qc, ahead(i))),
            (_, []) => {}
        }
    }
}

/// Where the exact raw segment of a quantised row starts (the stride when there is none).
fn split_of(db: &QuantizedDatabase) -> usize {
    db.quantizer()
        .raw_segment_start(db.dim())
        .unwrap_or(db.stride())
        .min(db.stride())
}

/// Index and value of the smallest distance (first on ties; NaN sorts last).
pub fn top1_of(distances: &[f32]) -> Option<Match> {
    let mut best: Option<Match> = None;
    for (i, &d) in distances.iter().enumerate() {
        if best.is_none_or(|b| d.total_cmp(&b.distance).is_lt()) {
            best = Some(Match {
                reference: i,
                distance: d,
            });
        }
    }
    best
}

/// The `k` smallest distances, smallest first (earlier index first on ties), into `out`.
pub fn top_k_of(distances: &[f32], k: usize, out: &mut Vec<Match>) {
    out.clear();
    if k == 0 {
        return;
    }
    for (i, &d) in distances.iter().enumerate() {
        if out.len() == k
            && out
                .last()
                .is_some_and(|w| !d.total_cmp(&w.distance).is_lt())
        {
            continue;
        }
        let at = out.partition_point(|m| !d.total_cmp(&m.distance).is_lt());
        if out.len() == k {
            out.pop();
        }
        out.insert(
            at,
            Match {
                reference: i,
                distance: d,
            },
        );
    }
}

/// An n_ref × n_query matrix of distances, row-major by reference as the reference pipeline's
/// (R, Q) array: `get(r, q)` = distance between reference r and query q.
#[derive(Debug, Clone, PartialEq)]
pub struct DistanceMatrix {
    n_ref: usize,
    n_query: usize,
    values: Vec<f64>,
}

impl DistanceMatrix {
    /// A matrix from `values[r · n_query + q]`; `None` when the length is not n_ref · n_query.
    pub fn new(n_ref: usize, n_query: usize, values: Vec<f64>) -> Option<Self> {
        (values.len() == n_ref * n_query).then_some(Self {
            n_ref,
            n_query,
            values,
        })
    }

    /// A matrix from query-major f32 distances `d[q · n_ref + r]` (the batched matcher's
    /// output).
    pub fn from_query_major(n_ref: usize, n_query: usize, d: &[f32]) -> Option<Self> {
        if d.len() != n_ref * n_query {
            return None;
        }
        let mut values = vec![0.0; d.len()];
        for (q, row) in d.chunks_exact(n_ref.max(1)).enumerate().take(n_query) {
            for (r, &v) in row.iter().enumerate() {
                values[r * n_query + q] = f64::from(v);
            }
        }
        Some(Self {
            n_ref,
            n_query,
            values,
        })
    }

    /// Number of references (rows).
    pub fn n_ref(&self) -> usize {
        self.n_ref
    }

    /// Number of queries (columns).
    pub fn n_query(&self) -> usize {
        self.n_query
    }

    /// Distance between reference `r` and query `q` (NaN out of range).
    pub fn get(&self, r: usize, q: usize) -> f64 {
        if r < self.n_ref && q < self.n_query {
            self.values[r * self.n_query + q]
        } else {
            f64::NAN
        }
    }

    /// All values, row-major by reference.
    pub fn values(&self) -> &[f64] {
        &self.values
    }

    /// All values, row-major by reference, handed over without a copy (e.g. to become a NumPy
    /// array's buffer).
    pub fn into_values(self) -> Vec<f64> {
        self.values
    }

    /// Best reference of query `q` and its distance (first on ties), `None` without references.
    pub fn top1(&self, q: usize) -> Option<(usize, f64)> {
        let mut best: Option<(usize, f64)> = None;
        for r in 0..self.n_ref {
            let d = self.get(r, q);
            if best.is_none_or(|(_, b)| d.total_cmp(&b).is_lt()) {
                best = Some((r, d));
            }
        }
        best
    }
}

/// The reference's f64 distance matrix: D[r, q] = (1/dim) Σ |ref_r − query_q|, for row-major
/// descriptor sets of `dim` values (within ~1e-14 of numpy's pairwise sums), with the fastest
/// kernels of this CPU ([`Matcher::distance_matrix_f64`] runs a matcher's own).
pub fn distance_matrix_f64(
    refs: &[f64],
    queries: &[f64],
    dim: usize,
) -> Result<DistanceMatrix, MatchError> {
    distance_matrix_on(Kernels::detect(), refs, queries, dim)
}

/// [`distance_matrix_f64`] on `kernels`.
fn distance_matrix_on(
    kernels: Kernels,
    refs: &[f64],
    queries: &[f64],
    dim: usize,
) -> Result<DistanceMatrix, MatchError> {
    if dim == 0 || !refs.len().is_multiple_of(dim) || !queries.len().is_multiple_of(dim) {
        return Err(MatchError::Shape {
            what: format!(
                "{} reference and {} query values are not multiples of {dim}",
                refs.len(),
                queries.len()
            ),
        });
    }
    let (n_ref, n_query) = (refs.len() / dim, queries.len() / dim);
    let entries = n_ref
        .checked_mul(n_query)
        .filter(|&n| n <= MAX_DISTANCE_ENTRIES)
        .ok_or(MatchError::TooLarge { n_ref, n_query })?;
    let mut values = vec![0.0; entries];
    // Blocks of 16 references (≈ 700 KiB) stay in L2 while every query passes over them.
    for (b, block) in refs.chunks(16 * dim).enumerate() {
        for (q, query) in queries.chunks_exact(dim).enumerate() {
            for (i, r) in block.chunks_exact(dim).enumerate() {
                values[(b * 16 + i) * n_query + q] = kernels.sad_f64(r, query) / dim as f64;
            }
        }
    }
    Ok(DistanceMatrix {
        n_ref,
        n_query,
        values,
    })
}

#[cfg(test)]
mod tests;
