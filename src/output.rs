//! Writing the output grid: `grid.exr` (the SH coefficients) and `grid.json` (placement,
//! units and [`Stats`]).
//!
//! **EXR layout.** One image of width `nx` and height `ny·nz`: slice `z` occupies rows
//! `z·ny … z·ny+ny−1`, the row within a slice is `y`, the column is `x` (row 0 is the first
//! line of the file, data window at (0, 0)). The file has one part with twelve `f32`
//! channels named `sh0.R sh0.G sh0.B … sh3.R sh3.G sh3.B` — the OpenEXR layer convention
//! `layer.channel`, so layer `shk` holds SH coefficient `k` and its channels `R, G, B` the
//! colours. Compression is ZIP (lossless). The header attributes [`ATTR_DIMS`] (`v3i`),
//! [`ATTR_ORIGIN`] (`v3f`) and [`ATTR_CELL_SIZE`] (`float`) repeat the grid placement.
//! Pixel `(x, z·ny + y)` of channel `shk.C` is `grid.data[12·i + 4·c + k]`,
//! `i = (z·ny + y)·nx + x`, `c` = 0, 1, 2 for R, G, B. A 3-band grid adds the layers
//! `sh4` … `sh8` ([`BAND2`]).
//!
//! **Two-sided cells** ([`crate::Sides`], [`SIDES`]). A grid with two-sided cells adds, per
//! cell (same pixels), the plane channels [`SIDE_CHANNELS`] `side.Nx side.Ny side.Nz side.h`
//! (unit normal `N`, offset `h` of the plane from the cell centre along `N` in cells; all
//! zero for a one-sided cell) and the layers `front.shk` and `back.shk` (`k` = 0…3, and
//! 4…8 for 3 bands; channels `R, G, B` as `shk`): the radiance SH of the cell's front (the
//! side `N` points to) and back, the cell's own coefficients where its centre stands for
//! that side, zero for a one-sided cell. [`read_grid`] makes both sides of every cell with a
//! non-zero normal a site. Grids without two-sided cells have none of these channels.

use crate::error::{Error, Result};
use crate::grid::{ShGrid, Sides, Stats};
use exr::prelude::{
    AnyChannel, AnyChannels, AttributeValue, Encoding, FlatSamples, Image, Layer, LayerAttributes, ReadChannels,
    ReadLayers, SmallVec, Text, Vec2, WritableImage,
};
use serde::ser::{Serialize, SerializeMap, Serializer};
use std::path::{Path, PathBuf};

/// File name of the coefficient image inside an output directory.
pub const EXR_FILE: &str = "grid.exr";
/// File name of the metadata inside an output directory.
pub const JSON_FILE: &str = "grid.json";

/// Names of the EXR layers, one per SH coefficient.
pub const LAYERS: [&str; 4] = ["sh0", "sh1", "sh2", "sh3"];
/// Names of the channels of every layer, one per colour.
pub const CHANNELS: [&str; 3] = ["R", "G", "B"];

/// EXR header attribute (`v3i`) holding the grid dims `[nx, ny, nz]`.
pub const ATTR_DIMS: &str = "lpvDims";
/// EXR header attribute (`v3f`) holding the grid origin (minimum corner, scene units).
pub const ATTR_ORIGIN: &str = "lpvOrigin";
/// EXR header attribute (`float`) holding the cell edge length (scene units).
pub const ATTR_CELL_SIZE: &str = "lpvCellSize";

/// The `units` string of `grid.json`.
pub const UNITS: &str = "SH coefficients of radiance, W/m^2/sr, at cell centres; 2-band real SH basis \
S0=1/(2 sqrt(pi)), S1=-sqrt(3)/(2 sqrt(pi)) y, S2=sqrt(3)/(2 sqrt(pi)) z, S3=-sqrt(3)/(2 sqrt(pi)) x";

/// The `layout` string of `grid.json`.
pub const LAYOUT: &str = "grid.exr: width nx, height ny*nz; slice z occupies rows z*ny..z*ny+ny-1, \
row within a slice = y, column = x (row 0 = first line, data window at 0,0); one part with f32 \
channels sh0.R sh0.G sh0.B ... sh3.B (OpenEXR layer convention: layer shk = SH coefficient k, \
channels R,G,B = colour), ZIP (lossless); pixel (x, z*ny+y) of shk.C = data[12*i + 4*c + k] with \
cell i = (z*ny+y)*nx+x and c = 0,1,2 for R,G,B; header attributes lpvDims (v3i), lpvOrigin (v3f), \
lpvCellSize (float) repeat the grid placement";

/// Names of the band-2 layers a 3-band grid adds ([`crate::Config::bands`]).
pub const BAND2_LAYERS: [&str; 5] = ["sh4", "sh5", "sh6", "sh7", "sh8"];

/// `grid.json`'s `band2` string (3-band grids only).
pub const BAND2: &str = "3 bands: grid.exr adds layers sh4..sh8 (channels R,G,B) holding band 2 of the radiance, \
                         basis S4=sqrt(15/pi)/2 xy, S5=-sqrt(15/pi)/2 yz, S6=sqrt(5/pi)/4 (3z^2-1), \
                         S7=-sqrt(15/pi)/2 xz, S8=sqrt(15/pi)/4 (x^2-y^2); irradiance adds (pi/4) sum_k L_k S_k(n)";

/// Full EXR channel name of coefficient `k` (0..=8), colour `c`: `"sh{k}.{R|G|B}"`.
pub fn channel_name(k: usize, c: usize) -> String {
    format!("sh{k}.{}", CHANNELS[c])
}

/// The plane channels of a grid with two-sided cells ([`crate::Sides::planes`]), per cell:
/// the unit normal `N` (x, y, z) and the offset `h` of the plane from the cell centre along
/// `N` (cells); all zero for a one-sided cell.
pub const SIDE_CHANNELS: [&str; 4] = ["side.Nx", "side.Ny", "side.Nz", "side.h"];

/// The layer prefixes of a two-sided cell's front (the side its normal points to) and back.
pub const SIDE_LAYERS: [&str; 2] = ["front", "back"];

/// Full EXR channel name of side `side` (0 front, 1 back), coefficient `k` (0..=8), colour
/// `c`: `"front.sh{k}.{R|G|B}"` or `"back.sh{k}.{R|G|B}"`.
pub fn side_channel_name(side: usize, k: usize, c: usize) -> String {
    format!("{}.{}", SIDE_LAYERS[side], channel_name(k, c))
}

/// `grid.json`'s `sides.layout` string (grids with two-sided cells only).
pub const SIDES: &str = "two-sided cells: grid.exr adds per cell (pixel as for shk) the f32 channels \
side.Nx side.Ny side.Nz (unit plane normal N, zero for a one-sided cell) and side.h (offset of the plane from \
the cell centre along N, cells), and the layers front.sh0..front.sh3 and back.sh0..back.sh3 (and sh4..sh8 for \
3 bands; channels R,G,B, layout of shk), the radiance SH of the cell's front (the side N points to) and back, \
the cell's own coefficients where its centre stands for that side, zero for a one-sided cell; a read at p \
takes, for each two-sided cell among its 8, the front where N.(q - c) - h >= 0 (q, c: p and the cell centre in \
cells from the grid corner), else the back, instead of the cell's sh values";

/// The side channels a grid with two-sided cells holds: [`SIDE_CHANNELS`], then the front
/// and back layers of coefficients `0..coeffs` (4 for 2 bands, 9 for 3).
fn side_channel_names(coeffs: usize) -> Vec<String> {
    let mut names: Vec<String> = SIDE_CHANNELS.iter().map(|s| s.to_string()).collect();
    for side in 0..2 {
        for k in 0..coeffs {
            for c in 0..3 {
                names.push(side_channel_name(side, k, c));
            }
        }
    }
    names
}

/// Why `grid`'s two-sided cells cannot be written, if they cannot: lengths that do not
/// match the grid or each other, a cell or site number out of range, a normal that is not
/// unit (within 1e-3) or a non-finite plane.
fn sides_problem(grid: &ShGrid) -> Option<String> {
    let s = &grid.sides;
    let cells = grid.spec.cell_count();
    if s.slot.len() != cells {
        return Some(format!("sides have {} cell slots, expected one per cell ({cells})", s.slot.len()));
    }
    if s.sites.len() != s.planes.len() {
        return Some(format!("sides have {} planes but {} site pairs", s.planes.len(), s.sites.len()));
    }
    if let Some(j) = s.slot.iter().find(|&&j| j != Sides::NONE && j as usize >= s.planes.len()) {
        return Some(format!("a cell's two-sided number {j} is past the {} planes", s.planes.len()));
    }
    let sites = s.site_count();
    if s.data.len() != sites * 12 {
        return Some(format!("sides have {} values, expected 12 × {sites} sites", s.data.len()));
    }
    let band2 = if grid.band2.is_empty() { 0 } else { sites * 15 };
    if s.band2.len() != band2 {
        return Some(format!("sides have {} band-2 values, expected {band2} (15 × {sites} sites)", s.band2.len()));
    }
    if let Some(site) = s.sites.iter().flatten().find(|&&v| v != Sides::NONE && v as usize >= sites) {
        return Some(format!("site number {site} is past the {sites} sites"));
    }
    for (j, p) in s.planes.iter().enumerate() {
        let len = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
        if !((len - 1.0).abs() <= 1e-3 && p[3].is_finite()) {
            return Some(format!("two-sided cell {j}'s plane {p:?} has no unit normal or a non-finite offset"));
        }
    }
    None
}

fn exr_err(path: &Path, e: exr::error::Error) -> Error {
    match e {
        exr::error::Error::Io(source) => Error::Io { path: path.to_path_buf(), source },
        other => Error::Exr { path: path.to_path_buf(), msg: other.to_string() },
    }
}

fn image_size(dims: [u32; 3]) -> (usize, usize) {
    (dims[0] as usize, dims[1] as usize * dims[2] as usize)
}

/// Writes the coefficients of `grid` as an EXR (see the module docs for the layout), with
/// the side channels where `grid` has two-sided cells ([`ShGrid::sides`]). Errors
/// ([`Error::Exr`]): coefficients, band 2 or sides whose lengths do not match the grid
/// (or, for the sides, a cell or site number out of range or a plane without a unit
/// normal).
pub fn write_grid_exr(grid: &ShGrid, path: &Path) -> Result<()> {
    let cells = grid.spec.cell_count();
    if grid.data.len() != cells * 12 {
        return Err(Error::Exr {
            path: path.to_path_buf(),
            msg: format!("grid has {} values, expected 12 × {cells} cells", grid.data.len()),
        });
    }
    let (width, height) = image_size(grid.spec.dims);
    // Pixel (x, row) with row = z·ny + y is cell i = row·nx + x: the EXR's row-major pixel
    // index equals the cell index.
    if !grid.band2.is_empty() && grid.band2.len() != cells * 15 {
        return Err(Error::Exr {
            path: path.to_path_buf(),
            msg: format!("grid has {} band-2 values, expected 15 × {cells} cells", grid.band2.len()),
        });
    }
    let mut channels: SmallVec<[AnyChannel<FlatSamples>; 4]> = SmallVec::new();
    for k in 0..4 {
        for c in 0..3 {
            let samples: Vec<f32> = grid.data.chunks_exact(12).map(|cell| cell[4 * c + k]).collect();
            channels.push(AnyChannel::new(channel_name(k, c).as_str(), FlatSamples::F32(samples)));
        }
    }
    if !grid.band2.is_empty() {
        for k in 0..5 {
            for c in 0..3 {
                let samples: Vec<f32> = grid.band2.chunks_exact(15).map(|cell| cell[5 * c + k]).collect();
                channels.push(AnyChannel::new(channel_name(4 + k, c).as_str(), FlatSamples::F32(samples)));
            }
        }
    }
    if !grid.sides.is_empty() {
        if let Some(msg) = sides_problem(grid) {
            return Err(Error::Exr { path: path.to_path_buf(), msg: format!("inconsistent two-sided cells: {msg}") });
        }
        side_channels(grid, &mut channels);
    }
    let mut attributes = LayerAttributes::default();
    let [nx, ny, nz] = grid.spec.dims;
    let o = grid.spec.origin;
    let other = &mut attributes.other;
    other.insert(Text::from(ATTR_DIMS), AttributeValue::IntVec3((nx as i32, ny as i32, nz as i32)));
    other.insert(Text::from(ATTR_ORIGIN), AttributeValue::FloatVec3((o.x, o.y, o.z)));
    other.insert(Text::from(ATTR_CELL_SIZE), AttributeValue::F32(grid.spec.cell_size));
    let layer = Layer::new(Vec2(width, height), attributes, Encoding::SMALL_LOSSLESS, AnyChannels::sort(channels));
    let mut bytes = std::io::Cursor::new(Vec::new());
    Image::from_layer(layer).write().to_buffered(&mut bytes).map_err(|e| exr_err(path, e))?;
    let mut bytes = bytes.into_inner();
    sort_header_attributes(&mut bytes)
        .map_err(|msg| Error::Exr { path: path.to_path_buf(), msg: format!("canonical header: {msg}") })?;
    std::fs::write(path, bytes).map_err(|source| Error::Io { path: path.to_path_buf(), source })
}

/// Appends the side channels of `grid` (two-sided, consistent: [`sides_problem`]) to
/// `channels`: per cell the plane ([`SIDE_CHANNELS`]) and both sides' coefficients, a side
/// without a site the cell's own, all zero for a one-sided cell.
fn side_channels(grid: &ShGrid, channels: &mut SmallVec<[AnyChannel<FlatSamples>; 4]>) {
    let s = &grid.sides;
    let cells = grid.spec.cell_count();
    for (a, name) in SIDE_CHANNELS.iter().enumerate() {
        let samples: Vec<f32> = (0..cells).map(|i| s.of(i).map_or(0.0, |j| s.planes[j][a])).collect();
        channels.push(AnyChannel::new(*name, FlatSamples::F32(samples)));
    }
    // (values per cell, the grid's, the sites', first coefficient)
    let mut sets = vec![(12, &grid.data, &s.data, 0)];
    if !grid.band2.is_empty() {
        sets.push((15, &grid.band2, &s.band2, 4));
    }
    for (per, own, sites, k0) in sets {
        let n = per / 3;
        for side in 0..2 {
            for k in 0..n {
                for c in 0..3 {
                    let at = n * c + k;
                    let samples: Vec<f32> = (0..cells)
                        .map(|i| match s.of(i) {
                            None => 0.0,
                            Some(j) => match s.sites[j][side] {
                                Sides::NONE => own[per * i + at],
                                site => sites[per * site as usize + at],
                            },
                        })
                        .collect();
                    let name = side_channel_name(side, k0 + k, c);
                    channels.push(AnyChannel::new(name.as_str(), FlatSamples::F32(samples)));
                }
            }
        }
    }
}

/// Sorts the attributes of a single-part EXR file's header by name, each attribute's bytes
/// unchanged, so that the same grid gives the same file in every run: the exr crate writes
/// the custom attributes in its `HashMap`'s order, which differs from map to map. The
/// header keeps its length, so the offset table after it stays valid; attribute order is
/// free in OpenEXR.
fn sort_header_attributes(bytes: &mut [u8]) -> std::result::Result<(), String> {
    // Magic number and version (4 bytes each); bit 12 of the version marks a multi-part file.
    let version = bytes.get(4..8).ok_or("shorter than the magic number and version")?;
    if version[1] & 0x10 != 0 {
        return Err("a multi-part file".into());
    }
    // Attributes: name\0 type\0 size (i32, little endian) value[size]; an empty name ends them.
    let nul = |b: &[u8], from: usize| {
        b.get(from..)
            .and_then(|t| t.iter().position(|&c| c == 0))
            .map(|i| from + i)
            .ok_or("an unterminated attribute name or type")
    };
    let (start, mut p) = (8, 8);
    let mut attrs: Vec<(Vec<u8>, std::ops::Range<usize>)> = Vec::new();
    loop {
        let name_end = nul(bytes, p)?;
        if name_end == p {
            break;
        }
        let size_at = nul(bytes, name_end + 1)? + 1;
        let size = bytes.get(size_at..size_at + 4).ok_or("a truncated attribute size")?;
        let size = usize::try_from(i32::from_le_bytes([size[0], size[1], size[2], size[3]]))
            .map_err(|_| "a negative attribute size")?;
        let end = size_at + 4 + size;
        if end > bytes.len() {
            return Err("an attribute past the end of the file".into());
        }
        attrs.push((bytes[p..name_end].to_vec(), p..end));
        p = end;
    }
    attrs.sort_by(|a, b| a.0.cmp(&b.0));
    let sorted: Vec<u8> = attrs.iter().flat_map(|(_, r)| bytes[r.clone()].to_vec()).collect();
    bytes[start..p].copy_from_slice(&sorted);
    Ok(())
}

/// Reads a grid EXR written by [`write_grid_exr`] back into the 12-per-cell layout of
/// [`ShGrid::data`]. `dims` are the grid's cells per axis (`grid.json`'s `dims`); the
/// image must be `nx` × `ny·nz` and hold the twelve `f32` channels `shk.R|G|B`.
pub fn read_grid_exr(path: &Path, dims: [u32; 3]) -> Result<Vec<f32>> {
    Ok(read_grid_exr_bands(path, dims)?.0)
}

/// [`read_grid_exr`] and, where the file holds the layers `sh4`…`sh8` (a 3-band grid),
/// band 2 in [`ShGrid::band2`]'s layout (else empty).
pub fn read_grid_exr_bands(path: &Path, dims: [u32; 3]) -> Result<(Vec<f32>, Vec<f32>)> {
    let (data, band2, _) = read_exr(path, dims, false)?;
    Ok((data, band2))
}

/// [`read_grid_exr_bands`] and the grid's two-sided cells ([`ShGrid::sides`]; empty where
/// the file has no side channels, module docs): every cell with a non-zero normal in
/// [`SIDE_CHANNELS`] is two-sided (numbered in cell order, `j`), and both its sides are
/// sites (front `2j`, back `2j + 1`) holding the file's `front.shk` / `back.shk` values, so
/// that a side the written grid took from the cell's centre reads the same. Values are
/// returned as they are (lossless, non-finite ones too: [`read_grid`] checks them). Errors
/// ([`Error::Exr`], naming the file): a file with some but not all of the side channels
/// (naming a missing one), and a cell whose normal is not unit (|N| more than 1e-3 off 1)
/// or whose plane is not finite (naming the cell).
pub fn read_grid_exr_sides(path: &Path, dims: [u32; 3]) -> Result<(Vec<f32>, Vec<f32>, Sides)> {
    read_exr(path, dims, true)
}

/// [`read_grid_exr_sides`], the side channels ignored unless `with_sides` (as the readers
/// of one-sided grids did before them).
fn read_exr(path: &Path, dims: [u32; 3], with_sides: bool) -> Result<(Vec<f32>, Vec<f32>, Sides)> {
    let fail = |msg: String| Error::Exr { path: path.to_path_buf(), msg };
    let image = exr::prelude::read()
        .no_deep_data()
        .largest_resolution_level()
        .all_channels()
        .all_layers()
        .all_attributes()
        .from_file(path)
        .map_err(|e| exr_err(path, e))?;
    let (width, height) = image_size(dims);
    let layer = image
        .layer_data
        .iter()
        .find(|l| l.channel_data.list.iter().any(|ch| ch.name.to_string() == channel_name(0, 0)))
        .ok_or_else(|| fail(format!("no channel {} (not a grid EXR)", channel_name(0, 0))))?;
    if let Some(AttributeValue::IntVec3((x, y, z))) = layer.attributes.other.get(&Text::from(ATTR_DIMS)) {
        if [*x as i64, *y as i64, *z as i64] != dims.map(i64::from) {
            return Err(fail(format!("file holds a grid of dims [{x}, {y}, {z}], expected {dims:?}")));
        }
    }
    if layer.size != Vec2(width, height) {
        return Err(fail(format!(
            "image is {}×{}, grid dims {dims:?} need {width}×{height}",
            layer.size.0, layer.size.1
        )));
    }
    let find = |name: &str| layer.channel_data.list.iter().find(|ch| ch.name.to_string() == name);
    // The samples of channel `name`, `why` saying what holds it where it is missing.
    let samples = |name: &str, why: &str| -> Result<&[f32]> {
        let channel = find(name).ok_or_else(|| fail(format!("channel {name} missing{why}")))?;
        match &channel.sample_data {
            FlatSamples::F32(v) => Ok(v.as_slice()),
            _ => Err(fail(format!("channel {name} is not f32"))),
        }
    };
    let mut data = vec![0f32; width * height * 12];
    for k in 0..4 {
        for c in 0..3 {
            for (cell, &v) in data.chunks_exact_mut(12).zip(samples(&channel_name(k, c), "")?) {
                cell[4 * c + k] = v;
            }
        }
    }
    let mut band2 = Vec::new();
    if find(&channel_name(4, 0)).is_some() {
        band2 = vec![0f32; width * height * 15];
        for k in 0..5 {
            for c in 0..3 {
                let why = " (a 3-band grid holds sh4..sh8)";
                for (cell, &v) in band2.chunks_exact_mut(15).zip(samples(&channel_name(4 + k, c), why)?) {
                    cell[5 * c + k] = v;
                }
            }
        }
    }
    let coeffs = if band2.is_empty() { 4 } else { 9 };
    let names = side_channel_names(coeffs);
    if !with_sides || names.iter().all(|n| find(n).is_none()) {
        return Ok((data, band2, Sides::default()));
    }
    let why = " (a grid with two-sided cells holds side.Nx, side.Ny, side.Nz, side.h and the layers front.shk, \
               back.shk of every coefficient k)";
    let plane: Vec<&[f32]> = SIDE_CHANNELS.iter().map(|n| samples(n, why)).collect::<Result<_>>()?;
    // values[side][3·k + c]: the samples of channel `side`.shk.c, k = 0..coeffs.
    let side_samples = |side: usize, k: usize, c: usize| samples(&side_channel_name(side, k, c), why);
    let mut values: Vec<Vec<&[f32]>> = Vec::new();
    for side in 0..2 {
        let mut v = Vec::new();
        for k in 0..coeffs {
            for c in 0..3 {
                v.push(side_samples(side, k, c)?);
            }
        }
        values.push(v);
    }
    let cells = width * height;
    let (nx, ny) = (dims[0] as usize, dims[1] as usize);
    let (mut slot, mut planes, mut sites) = (vec![Sides::NONE; cells], Vec::new(), Vec::new());
    let (mut sdata, mut sband2) = (Vec::new(), Vec::new());
    for (i, slot) in slot.iter_mut().enumerate() {
        let p: [f32; 4] = std::array::from_fn(|a| plane[a][i]);
        let at = || format!("cell ({}, {}, {})", i % nx, (i / nx) % ny, i / (nx * ny));
        if let Some(a) = p.iter().position(|v| !v.is_finite()) {
            return Err(fail(format!("non-finite value {} in {} at {}", p[a], SIDE_CHANNELS[a], at())));
        }
        let len = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
        if len == 0.0 {
            continue;
        }
        if (len - 1.0).abs() > 1e-3 {
            return Err(fail(format!(
                "{}: side normal ({}, {}, {}) is not unit (|N| = {len}; a one-sided cell has a zero normal)",
                at(),
                p[0],
                p[1],
                p[2]
            )));
        }
        let j = planes.len() as u32;
        *slot = j;
        planes.push(p);
        sites.push([2 * j, 2 * j + 1]);
        for v in &values {
            let at = |k: usize, c: usize| v[3 * k + c][i];
            sdata.extend((0..12).map(|x| at(x % 4, x / 4)));
            if !band2.is_empty() {
                sband2.extend((0..15).map(|x| at(4 + x % 5, x / 5)));
            }
        }
    }
    if planes.is_empty() {
        return Ok((data, band2, Sides::default()));
    }
    let mut sides = Sides::new(slot, planes, sites);
    sides.data = sdata;
    sides.band2 = sband2;
    Ok((data, band2, sides))
}

/// Per-stage timings serialized as a JSON object in pipeline order, `total` last.
struct Timings<'a>(&'a Stats);

impl Serialize for Timings<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        let mut map = s.serialize_map(Some(self.0.timings_ms.len() + 1))?;
        for (stage, ms) in &self.0.timings_ms {
            map.serialize_entry(stage, ms)?;
        }
        map.serialize_entry("total", &self.0.total_ms)?;
        map.end()
    }
}

#[derive(serde::Serialize)]
struct JsonStats<'a> {
    vpl_count: u64,
    vpls_outside: u64,
    rsm_flux: [f64; 3],
    injected_flux: [f64; 3],
    flux_per_step: &'a [[f64; 3]],
    timings_ms: Timings<'a>,
    /// More than one bounce ([`crate::Config::bounces`]): what the bounces did (absent for
    /// one bounce, whose grid.json is as before).
    #[serde(skip_serializing_if = "Option::is_none")]
    bounces: Option<JsonBounces<'a>>,
}

#[derive(serde::Serialize)]
struct JsonBounces<'a> {
    /// The animated mode's bounces, re-emitted from the previous frame's grid
    /// ([`crate::bounce::Feedback`]).
    from_previous_frame: bool,
    /// Bounces after the first whose light was gathered.
    gathered: u32,
    /// Flux (W) each bounce after the first re-emitted, bounce 2 first.
    flux: &'a [[f64; 3]],
    /// The geometric tail's factor on the last gathered bounce (`--bounces all`).
    #[serde(skip_serializing_if = "Option::is_none")]
    tail: Option<[f32; 3]>,
    surfels: usize,
    surfels_outside: usize,
    surfels_enclosed: usize,
    feedback_outside: usize,
}

/// One entry of `grid.json`'s `cascades`.
#[derive(serde::Serialize, serde::Deserialize)]
struct JsonCascade {
    dims: [u32; 3],
    origin: [f32; 3],
    cell_size: f32,
    /// Transport steps of this cascade (0: the gather has none).
    steps: usize,
    /// The file holding this cascade's coefficients in `grid.exr`'s layout.
    exr: String,
    #[serde(default)]
    injected_flux: [f64; 3],
    #[serde(default)]
    vpls_outside: u64,
    /// Gather directions of this cascade's cells (0: a propagating formulation).
    #[serde(default)]
    directions: u32,
}

#[derive(serde::Serialize)]
struct JsonGrid<'a> {
    dims: [u32; 3],
    origin: [f32; 3],
    cell_size: f32,
    units: &'static str,
    exr: &'static str,
    layout: &'static str,
    stats: JsonStats<'a>,
    cascades: Vec<JsonCascade>,
    /// 3 for a 3-band grid (absent for 2 bands, whose grid.json is as before).
    #[serde(skip_serializing_if = "Option::is_none")]
    bands: Option<u32>,
    #[serde(skip_serializing_if = "Option::is_none")]
    band2: Option<&'static str>,
    /// The two-sided cells (absent for a one-sided grid, whose grid.json is as before).
    #[serde(skip_serializing_if = "Option::is_none")]
    sides: Option<JsonSides>,
}

/// `grid.json`'s `sides` ([`crate::Sides`]).
#[derive(serde::Serialize)]
struct JsonSides {
    /// Two-sided cells.
    cells: usize,
    /// Sides gathered at a site of their own (the others are the cell's centre value).
    sites: usize,
    /// [`crate::config::SIDE_PROBE_OFFSET`] (cells).
    probe_offset_cells: f32,
    /// [`crate::config::SIDED_READ_OFFSET_CELLS`] (cells).
    read_offset_cells: f32,
    /// [`SIDES`].
    layout: &'static str,
}

/// File name of cascade `k`'s coefficients when a grid has more than one cascade
/// (`grid_c{k}.exr`; cascade 0 is also written as [`EXR_FILE`]).
pub fn cascade_exr_file(k: usize) -> String {
    format!("grid_c{k}.exr")
}

/// The file each cascade of `grid` is written to: [`EXR_FILE`] for a single grid,
/// [`cascade_exr_file`] otherwise.
fn cascade_files(grid: &ShGrid) -> Vec<String> {
    let n = grid.coarser.len() + 1;
    if n == 1 {
        vec![EXR_FILE.to_string()]
    } else {
        (0..n).map(cascade_exr_file).collect()
    }
}

/// The `grid.json` text of `grid` (pretty-printed); with two-sided cells it has the key
/// `sides`: `{"cells", "sites", "probe_offset_cells", "read_offset_cells", "layout"}`
/// (counts of [`crate::Sides::len`] and [`crate::Sides::site_count`], the offsets in
/// cells, [`SIDES`]).
pub fn grid_json(grid: &ShGrid) -> String {
    let st = &grid.stats;
    let doc = JsonGrid {
        dims: grid.spec.dims,
        origin: grid.spec.origin.to_array(),
        cell_size: grid.spec.cell_size,
        units: UNITS,
        exr: EXR_FILE,
        layout: LAYOUT,
        stats: JsonStats {
            vpl_count: st.vpl_count,
            vpls_outside: st.vpls_outside,
            rsm_flux: st.rsm_flux,
            injected_flux: st.injected_flux,
            flux_per_step: &st.flux_per_step,
            timings_ms: Timings(st),
            bounces: (!st.bounces.flux.is_empty()).then(|| JsonBounces {
                from_previous_frame: st.bounces.from_previous_frame,
                gathered: st.bounces.gathered,
                flux: &st.bounces.flux,
                tail: st.bounces.tail,
                surfels: st.bounces.surfels,
                surfels_outside: st.bounces.surfels_outside,
                surfels_enclosed: st.bounces.surfels_enclosed,
                feedback_outside: st.bounces.feedback_outside,
            }),
        },
        cascades: grid
            .cascades()
            .into_iter()
            .zip(cascade_files(grid))
            .map(|(g, exr)| JsonCascade {
                dims: g.spec.dims,
                origin: g.spec.origin.to_array(),
                cell_size: g.spec.cell_size,
                steps: g.stats.flux_per_step.len(),
                exr,
                injected_flux: g.stats.injected_flux,
                vpls_outside: g.stats.vpls_outside,
                directions: g.stats.gather_directions,
            })
            .collect(),
        bands: (!grid.band2.is_empty()).then_some(3),
        band2: (!grid.band2.is_empty()).then_some(BAND2),
        sides: (!grid.sides.is_empty()).then(|| JsonSides {
            cells: grid.sides.len(),
            sites: grid.sides.site_count(),
            probe_offset_cells: crate::config::SIDE_PROBE_OFFSET,
            read_offset_cells: crate::config::SIDED_READ_OFFSET_CELLS,
            layout: SIDES,
        }),
    };
    // Serializing plain numbers, strings and arrays into a String cannot fail.
    serde_json::to_string_pretty(&doc).expect("grid.json serialization") + "\n"
}

/// Writes `grid.json` (placement, units, EXR layout and statistics) to `path`.
pub fn write_grid_json(grid: &ShGrid, path: &Path) -> Result<()> {
    std::fs::write(path, grid_json(grid)).map_err(|source| Error::Io { path: path.to_path_buf(), source })
}

/// Creates `dir` (and its parents) and writes `dir/grid.exr` and `dir/grid.json`; with
/// cascades also every cascade as `dir/grid_c{k}.exr` (cascade 0 is `grid.exr` too, so
/// single-grid readers keep working).
pub fn write_grid(grid: &ShGrid, dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|source| Error::Io { path: dir.to_path_buf(), source })?;
    write_grid_exr(grid, &dir.join(EXR_FILE))?;
    if !grid.coarser.is_empty() {
        for (g, file) in grid.cascades().into_iter().zip(cascade_files(grid)) {
            write_grid_exr(g, &dir.join(file))?;
        }
    }
    write_grid_json(grid, &dir.join(JSON_FILE))
}

/// The placement keys of a `grid.json` ([`read_grid`] ignores every other key).
#[derive(serde::Deserialize)]
struct JsonPlacement {
    dims: [u32; 3],
    origin: [f32; 3],
    cell_size: f32,
    /// Absent in files written before cascades (one grid).
    #[serde(default)]
    cascades: Vec<JsonCascade>,
}

/// Reads a grid written by [`write_grid`] (or any tool writing the same layout) from
/// `dir`: the placement (`dims`, `origin`, `cell_size`) from `dir/grid.json`, the
/// coefficients from `dir/grid.exr` ([`read_grid_exr`]); with more than one entry in
/// `grid.json`'s `cascades`, every cascade from its own file into [`ShGrid::coarser`].
/// A single grid's two-sided cells come from `grid.exr`'s side channels
/// ([`read_grid_exr_sides`]; cascades have none).
/// The returned grid's [`Stats`] are empty: `grid.json`'s statistics describe the frame
/// that wrote it, not a read. A missing file is an error naming it, and so is a non-finite
/// coefficient (with its cell and coefficient, as for a frame's own output; a side's with
/// its side and channel too).
pub fn read_grid(dir: &Path) -> Result<ShGrid> {
    let (exr, json) = output_paths(dir);
    let text = std::fs::read_to_string(&json).map_err(|source| Error::Io { path: json.clone(), source })?;
    let p: JsonPlacement = serde_json::from_str(&text)
        .map_err(|e| Error::Json { path: json.clone(), msg: format!("not a grid.json: {e}") })?;
    let placement = |dims: [u32; 3], origin: [f32; 3], cell: f32| {
        crate::grid::GridSpec::new(dims, glam::Vec3::from_array(origin), cell)
            .map_err(|e| Error::Json { path: json.clone(), msg: format!("invalid placement: {e}") })
    };
    if p.cascades.len() > 1 {
        let mut grids = p
            .cascades
            .iter()
            .map(|c| {
                let spec = placement(c.dims, c.origin, c.cell_size)?;
                let path = dir.join(&c.exr);
                let (data, band2) = read_grid_exr_bands(&path, c.dims)?;
                check_read_finite(&path, &spec, &data, &band2)?;
                Ok(ShGrid { spec, data, band2, stats: Stats::default(), coarser: Vec::new(), sides: Sides::default() })
            })
            .collect::<Result<Vec<_>>>()?;
        let mut grid = grids.remove(0);
        grid.coarser = grids;
        return Ok(grid);
    }
    let spec = placement(p.dims, p.origin, p.cell_size)?;
    let (data, band2, sides) = read_grid_exr_sides(&exr, p.dims)?;
    check_read_finite(&exr, &spec, &data, &band2)?;
    check_read_finite_sides(&exr, &spec, &sides)?;
    Ok(ShGrid { spec, data, band2, stats: Stats::default(), coarser: Vec::new(), sides })
}

/// [`read_grid`]'s check of a grid file's coefficients (bands 0–1 `data`, band 2 `band2`,
/// empty for 2 bands): a non-finite value is an error naming the file, the cell and the
/// coefficient, as a frame's own non-finite output is.
fn check_read_finite(path: &Path, spec: &crate::grid::GridSpec, data: &[f32], band2: &[f32]) -> Result<()> {
    use crate::limits::{first_non_finite, non_finite_band2_message, non_finite_message};
    let msg = match (first_non_finite(data, 12, spec), first_non_finite(band2, 15, spec)) {
        (Some(at), _) => non_finite_message("the grid", at),
        (None, Some(at)) => non_finite_band2_message("the grid's band 2", at),
        (None, None) => return Ok(()),
    };
    Err(Error::Exr { path: path.to_path_buf(), msg })
}

/// [`check_read_finite`] for the two-sided cells a grid file holds
/// ([`read_grid_exr_sides`]): a non-finite side value is an error naming the file, the
/// cell, the side, the channel and the coefficient.
fn check_read_finite_sides(path: &Path, spec: &crate::grid::GridSpec, sides: &Sides) -> Result<()> {
    for (values, per) in [(&sides.data, 12), (&sides.band2, 15)] {
        let Some(at) = values.iter().position(|v| !v.is_finite()) else { continue };
        let site = (at / per) as u32;
        let (j, side) =
            (0..sides.len()).flat_map(|j| [(j, 0), (j, 1)]).find(|&(j, k)| sides.sites[j][k] == site).unwrap_or((0, 0));
        let cell = sides.slot.iter().position(|&s| s as usize == j).unwrap_or(0);
        let (nx, ny) = (spec.dims[0] as usize, spec.dims[1] as usize);
        let x = at % per;
        let (k, c) = if per == 12 { (x % 4, x / 4) } else { (4 + x % 5, x / 5) };
        let coefficient =
            if per == 12 { format!("coefficient {x}") } else { format!("coefficient {k} of channel {c}") };
        let msg = format!(
            "non-finite value {} in the grid's {} side at cell ({}, {}, {}), {coefficient} ({})",
            values[at],
            SIDE_LAYERS[side],
            cell % nx,
            (cell / nx) % ny,
            cell / (nx * ny),
            side_channel_name(side, k, c)
        );
        return Err(Error::Exr { path: path.to_path_buf(), msg });
    }
    Ok(())
}

/// Paths of the two files [`write_grid`] writes into `dir`: `(grid.exr, grid.json)`.
pub fn output_paths(dir: &Path) -> (PathBuf, PathBuf) {
    (dir.join(EXR_FILE), dir.join(JSON_FILE))
}
