//! Seed-mode descriptors, distance matrices and event frames on NumPy arrays.

use fastslow::events::{HEIGHT, PIXELS, WIDTH};
use fastslow::vpr::SEED_DESCRIPTOR_LEN;
use fastslow::vpr::descriptor::DescriptorExtractor;
use fastslow::vpr::frames::{CountMode, FrameBuilder, FrameConfig, reference_frames};
use fastslow::vpr::matcher::distance_matrix_f64;
use numpy::ndarray::{Array1, Array2, Array4};
use numpy::{PyArray1, PyArray2, PyArray4, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2};
use numpy::{PyReadonlyArray4, PyUntypedArrayMethods};
use pyo3::prelude::*;

use crate::err;
use crate::events::for_each_chunk;

/// Bytes of one reference frame image (260 × 346 × 3).
const FRAME_BYTES: usize = 3 * PIXELS;

/// Seed-mode descriptors of `frames` (N, 260, 346, 3) uint8 → (N, 5590) float64, computed
/// exactly as `fastslow vpr descriptors` does. The frames are read in place (no copy); the
/// descriptors are written straight into the returned array. Releases the GIL.
#[pyfunction]
pub fn descriptors<'py>(
    py: Python<'py>,
    frames: PyReadonlyArray4<'py, u8>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let shape = frames.shape().to_vec();
    if shape[1..] != [HEIGHT as usize, WIDTH as usize, 3] {
        return Err(err(format!(
            "frames: need shape (N, 260, 346, 3), found {shape:?}"
        )));
    }
    let images = frames
        .as_slice()
        .map_err(|_| err("frames: need a C-contiguous array"))?;
    let n = shape[0];
    let out = PyArray2::<f64>::zeros(py, [n, SEED_DESCRIPTOR_LEN], false);
    let mut rw = out.readwrite();
    let values = rw.as_slice_mut().map_err(err)?;
    py.detach(|| {
        let mut extractor = DescriptorExtractor::new();
        for (i, (image, desc)) in images
            .chunks_exact(FRAME_BYTES)
            .zip(values.chunks_exact_mut(SEED_DESCRIPTOR_LEN))
            .enumerate()
        {
            extractor
                .seed_from_image(image, desc)
                .map_err(|e| format!("frame {i}: {e}"))?;
        }
        Ok::<(), String>(())
    })
    .map_err(err)?;
    drop(rw);
    Ok(out)
}

/// Checks a (n, d) descriptor array: d > 0 and every value finite; returns (values, d).
fn descriptor_rows<'a>(
    a: &'a PyReadonlyArray2<'_, f64>,
    what: &str,
) -> PyResult<(&'a [f64], usize)> {
    let d = a.shape()[1];
    if d == 0 {
        return Err(err(format!("{what}: descriptors have no values")));
    }
    let values = a
        .as_slice()
        .map_err(|_| err(format!("{what}: need a C-contiguous array")))?;
    if let Some(at) = values.iter().position(|v| !v.is_finite()) {
        return Err(err(format!(
            "{what}: row {} column {}: descriptor value {} is not finite",
            at / d,
            at % d,
            values[at]
        )));
    }
    Ok((values, d))
}

/// The (R, Q) mean-absolute-difference matrix between reference and query descriptors, as
/// `fastslow vpr distances` computes it (after dropping the first `drop_leading` rows of
/// each set). Inputs are read in place; the result owns the matrix the kernel wrote (no
/// copy). Releases the GIL.
#[pyfunction]
#[pyo3(signature = (reference, query, drop_leading = 0))]
pub fn distances<'py>(
    py: Python<'py>,
    reference: PyReadonlyArray2<'py, f64>,
    query: PyReadonlyArray2<'py, f64>,
    drop_leading: usize,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let (refs, dr) = descriptor_rows(&reference, "reference")?;
    let (queries, dq) = descriptor_rows(&query, "query")?;
    if dr != dq {
        return Err(err(format!(
            "reference descriptors have {dr} values, query descriptors {dq}"
        )));
    }
    let skip = |v: &[f64], what: &str| -> PyResult<usize> {
        let n = v.len() / dr;
        if drop_leading >= n {
            return Err(err(format!(
                "drop_leading {drop_leading} leaves no {what} descriptors (the set has {n})"
            )));
        }
        Ok(drop_leading * dr)
    };
    let (r0, q0) = (skip(refs, "reference")?, skip(queries, "query")?);
    let d = py
        .detach(|| distance_matrix_f64(&refs[r0..], &queries[q0..], dr))
        .map_err(err)?;
    let (n_ref, n_query) = (d.n_ref(), d.n_query());
    let values = d.into_values();
    let matrix = Array2::from_shape_vec((n_ref, n_query), values).map_err(err)?;
    Ok(PyArray2::from_owned_array(py, matrix))
}

/// Event frames of an event byte array, in the reference image layout: returns (images
/// (N, 260, 346, 3) uint8 with channel 0 = OFF and channel 2 = ON counts, window starts µs
/// (N,), events counted per frame (N,)). `offline` picks the reference pipeline's windowing
/// (t0 = first event, last incomplete window dropped); otherwise the online builder of the
/// live pipeline (complete windows only, time jumps longer than `max_gap_windows` skipped).
/// Releases the GIL.
#[pyfunction]
#[pyo3(signature = (events, window_us = 66_000, offline = false, wrap = false, max_gap_windows = 1000))]
#[allow(clippy::type_complexity)]
pub fn event_frames<'py>(
    py: Python<'py>,
    events: PyReadonlyArray1<'py, u8>,
    window_us: u64,
    offline: bool,
    wrap: bool,
    max_gap_windows: u64,
) -> PyResult<(
    Bound<'py, PyArray4<u8>>,
    Bound<'py, PyArray1<u64>>,
    Bound<'py, PyArray1<u64>>,
)> {
    if window_us == 0 {
        return Err(err("window_us must be at least 1 µs"));
    }
    let bytes = events
        .as_slice()
        .map_err(|_| err("events: need a C-contiguous array"))?;
    let count_mode = if wrap {
        CountMode::Wrap
    } else {
        CountMode::Saturate
    };
    let (images, starts, counts) = py
        .detach(|| {
            let mut images: Vec<u8> = Vec::new();
            let mut starts = Vec::new();
            let mut counts = Vec::new();
            let mut push = |f: &fastslow::vpr::frames::EventFrame| {
                let at = images.len();
                images.resize(at + FRAME_BYTES, 0);
                f.write_reference_image(&mut images[at..]);
                starts.push(f.start_us);
                counts.push(f.events);
            };
            if offline {
                let mut all = Vec::with_capacity(bytes.len() / crate::events::EVENT_BYTES);
                for_each_chunk(bytes, |c| {
                    all.extend_from_slice(c);
                    Ok(())
                })?;
                let (frames, _) = reference_frames(&all, window_us, count_mode);
                frames.iter().for_each(&mut push);
            } else {
                let mut builder = FrameBuilder::new(FrameConfig {
                    window_us,
                    count_mode,
                    max_gap_windows,
                });
                for_each_chunk(bytes, |c| {
                    builder.push_events(c, &mut push);
                    Ok(())
                })?;
            }
            Ok::<_, String>((images, starts, counts))
        })
        .map_err(err)?;
    let n = starts.len();
    let images =
        Array4::from_shape_vec((n, HEIGHT as usize, WIDTH as usize, 3), images).map_err(err)?;
    Ok((
        PyArray4::from_owned_array(py, images),
        PyArray1::from_owned_array(py, Array1::from_vec(starts)),
        PyArray1::from_owned_array(py, Array1::from_vec(counts)),
    ))
}
