//! FITS image I/O through cfitsio (the `fitsio` crate's bundled library, called via `fitsio::sys`).
//!
//! Reading takes the first 2-D image HDU (or a chosen one) of a plain, gzip-compressed or
//! tile-compressed (fpack) file, any BITPIX, applying BZERO/BSCALE; NaN and BLANK pixels come
//! back masked with data 0.0. Writing is atomic: a temporary file in the target folder is
//! written, flushed to disk and renamed over the target.
//!
//! Files are opened with cfitsio's "disk file" entry points (`ffdkopn`, `ffdkinit`), so a path
//! is never parsed as cfitsio extended-filename syntax (brackets in names are harmless).

use std::ffi::{CStr, CString, c_char, c_int};
use std::path::{Path, PathBuf};
use std::ptr;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Mutex, MutexGuard};

use fitsio::sys;

use super::error::Error;
use super::frame::Image;
use super::header::{Card, CardValue, Header, is_structural, parse_value};

/// Which HDU to read. Indices are 0-based as in astropy (`0` = primary HDU).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum HduSelector {
    Index(usize),
    /// EXTNAME (or HDUNAME), matched case-insensitively by cfitsio.
    Name(String),
}

impl std::fmt::Display for HduSelector {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            HduSelector::Index(i) => write!(f, "#{i}"),
            HduSelector::Name(n) => write!(f, "'{n}'"),
        }
    }
}

/// Pixel type on disk.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Bitpix {
    U8,
    I16,
    I32,
    I64,
    F32,
    F64,
}

impl Bitpix {
    pub fn code(self) -> i32 {
        match self {
            Bitpix::U8 => 8,
            Bitpix::I16 => 16,
            Bitpix::I32 => 32,
            Bitpix::I64 => 64,
            Bitpix::F32 => -32,
            Bitpix::F64 => -64,
        }
    }
    pub fn is_float(self) -> bool {
        matches!(self, Bitpix::F32 | Bitpix::F64)
    }
}

/// Tile compression (fpack's format). Float images are always compressed losslessly with GZIP
/// (no quantization), whatever is asked, because Rice on floats would quantize them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Compression {
    Rice,
    Gzip,
}

/// How [`write_image_with`] stores pixels. Physical value = BZERO + BSCALE * stored value.
#[derive(Debug, Clone, PartialEq)]
pub struct WriteOptions {
    pub bitpix: Bitpix,
    pub bzero: f64,
    pub bscale: f64,
    /// Stored value of masked pixels in an integer image (the BLANK keyword). Required when an
    /// integer image has masked pixels; ignored for float images (masked pixels become NaN).
    pub blank: Option<i64>,
    pub compression: Option<Compression>,
}

impl Default for WriteOptions {
    fn default() -> Self {
        WriteOptions {
            bitpix: Bitpix::F32,
            bzero: 0.0,
            bscale: 1.0,
            blank: None,
            compression: None,
        }
    }
}

/// Writes `image` as a float32 (BITPIX -32) primary HDU with `cards` after the structural
/// keywords, replacing `path` atomically. Masked pixels are written as NaN.
pub fn write_image(path: &Path, image: &Image, cards: &[Card]) -> Result<(), Error> {
    write_image_with(path, image, cards, &WriteOptions::default())
}

/// [`write_image`] with a chosen BITPIX, scaling, BLANK and compression. With compression the
/// file holds an empty primary HDU and the image in a tile-compressed extension, as fpack makes.
pub fn write_image_with(
    path: &Path,
    image: &Image,
    cards: &[Card],
    opts: &WriteOptions,
) -> Result<(), Error> {
    let bad = |reason: String| Error::BadWrite {
        path: path.to_path_buf(),
        reason,
    };
    let n = image.width * image.height;
    if image.width == 0 || image.height == 0 {
        return Err(bad(format!("empty image {}x{}", image.width, image.height)));
    }
    if image.data.len() != n || (!image.mask.is_empty() && image.mask.len() != n) {
        return Err(bad(format!(
            "image {}x{} holds {} values and {} mask flags",
            image.width,
            image.height,
            image.data.len(),
            image.mask.len()
        )));
    }
    if !(opts.bscale.is_finite() && opts.bscale != 0.0 && opts.bzero.is_finite()) {
        return Err(bad(format!(
            "BSCALE {} / BZERO {} unusable",
            opts.bscale, opts.bzero
        )));
    }
    if path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("gz"))
    {
        // A plain FITS file under a .gz name would mislead every other tool.
        return Err(bad(
            "gzip output is not supported; use tile compression (Compression::Rice, .fz)".into(),
        ));
    }
    for c in cards {
        check_card(c).map_err(|e| bad(e.to_string()))?;
    }
    let masked = |k: usize| (!image.mask.is_empty() && image.mask[k]) || !image.data[k].is_finite();
    let any_masked = (0..n).any(masked);
    if any_masked && !opts.bitpix.is_float() && opts.blank.is_none() {
        return Err(bad(
            "the image has masked pixels: an integer BITPIX needs a BLANK value".into(),
        ));
    }
    let file_name = path
        .file_name()
        .ok_or_else(|| bad("no file name".into()))?
        .to_string_lossy()
        .into_owned();
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let tmp = dir.join(format!(
        ".{file_name}.tmp-{}-{}",
        std::process::id(),
        COUNTER.fetch_add(1, Ordering::Relaxed)
    ));
    let result = write_to(&tmp, path, image, cards, opts, &masked).and_then(|()| {
        // cfitsio has closed the file; make its bytes durable before the rename publishes them.
        let f = std::fs::File::open(&tmp).map_err(|source| Error::Io {
            path: path.to_path_buf(),
            source,
        })?;
        f.sync_all().map_err(|source| Error::Io {
            path: path.to_path_buf(),
            source,
        })?;
        std::fs::rename(&tmp, path).map_err(|source| Error::Io {
            path: path.to_path_buf(),
            source,
        })
    });
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

fn check_card(c: &Card) -> Result<(), Error> {
    let key = c.key.as_str();
    if key.is_empty()
        || !key
            .bytes()
            .all(|b| b.is_ascii_uppercase() || b.is_ascii_digit() || b == b'-' || b == b'_')
    {
        return Err(Error::value(format!(
            "keyword {key:?}: only A-Z, 0-9, '-' and '_' are allowed"
        )));
    }
    // Longer keys are written with the HIERARCH convention, as cfitsio and astropy read them.
    if key.len() > 60 {
        return Err(Error::value(format!(
            "keyword {key:?} is too long for a card"
        )));
    }
    if is_structural(key) || matches!(key, "COMMENT" | "HISTORY" | "CONTINUE") {
        return Err(Error::value(format!(
            "keyword {key} is structural or commentary; the writer handles it"
        )));
    }
    match &c.value {
        CardValue::Float(v) if !v.is_finite() => Err(Error::value(format!(
            "keyword {key}: {v} cannot be written in FITS"
        ))),
        CardValue::Str(s) if !s.bytes().all(|b| (32..127).contains(&b)) => Err(Error::value(
            format!("keyword {key}: string value has non-printable or non-ASCII characters"),
        )),
        _ => Ok(()),
    }
}

fn write_to(
    tmp: &Path,
    target: &Path,
    image: &Image,
    cards: &[Card],
    opts: &WriteOptions,
    masked: &dyn Fn(usize) -> bool,
) -> Result<(), Error> {
    let _ = std::fs::remove_file(tmp);
    // Errors name the target file: the temporary name means nothing to the user.
    let mut f = Fits::create(tmp, target)?;
    let mut status: c_int = 0;
    let fp = f.ptr;
    if let Some(c) = opts.compression {
        let ctype = if opts.bitpix.is_float() {
            sys::GZIP_1
        } else {
            match c {
                Compression::Rice => sys::RICE_1,
                Compression::Gzip => sys::GZIP_1,
            }
        };
        // SAFETY: `fp` is the open handle of `f`; buffers passed hold `n` elements (or the named fixed size) and outlive the call.
        unsafe {
            sys::fits_set_compression_type(fp, ctype as c_int, &mut status);
            if opts.bitpix.is_float() {
                sys::fits_set_quantize_level(fp, 0.0, &mut status);
            }
        }
        f.check(status, "setting tile compression")?;
    }
    let mut naxes: [sys::LONGLONG; 2] = [image.width as i64, image.height as i64];
    // SAFETY: `fp` is the open handle of `f`; buffers passed hold `n` elements (or the named fixed size) and outlive the call.
    unsafe { sys::ffcrimll(fp, opts.bitpix.code(), 2, naxes.as_mut_ptr(), &mut status) };
    f.check(status, "creating the image HDU")?;

    if opts.compression.is_some() && opts.bitpix == Bitpix::I64 {
        return Err(Error::BadWrite {
            path: target.to_path_buf(),
            reason: "cfitsio cannot tile-compress BITPIX 64".into(),
        });
    }
    let n = image.width * image.height;
    if opts.bitpix.is_float() {
        for c in cards {
            f.write_card(c)?;
        }
        // Masked pixels get a sentinel that cfitsio swaps for NaN; no finite pixel equals it.
        let sentinel = f64::NEG_INFINITY;
        let mut buf: Vec<f64> = (0..n)
            .map(|k| if masked(k) { sentinel } else { image.data[k] })
            .collect();
        // SAFETY: `fp` is the open handle of `f`; buffers passed hold `n` elements (or the named fixed size) and outlive the call.
        unsafe {
            sys::ffppnd(
                fp,
                1,
                1,
                n as sys::LONGLONG,
                buf.as_mut_ptr(),
                sentinel,
                &mut status,
            )
        };
        f.check(status, "writing pixels")?;
        return f.close();
    }

    // Integers are converted here, not by cfitsio: its tile compressor refuses implicit
    // conversions, and doing it here lets an out-of-range value be reported by pixel.
    let stored = stored_values(target, image, opts, masked)?;
    if opts.bzero != 0.0 || opts.bscale != 1.0 {
        f.write_card(&Card::float(
            "BZERO",
            opts.bzero,
            "physical = BZERO + BSCALE * stored",
        ))?;
        f.write_card(&Card::float(
            "BSCALE",
            opts.bscale,
            "physical = BZERO + BSCALE * stored",
        ))?;
    }
    if let Some(b) = opts.blank {
        f.write_card(&Card::int("BLANK", b, "stored value of undefined pixels"))?;
    }
    for c in cards {
        f.write_card(c)?;
    }
    // The keywords above describe the stored values; cfitsio must write them unscaled.
    // SAFETY: `fp` is the open handle of `f`; buffers passed hold `n` elements (or the named fixed size) and outlive the call.
    unsafe { sys::ffpscl(fp, 1.0, 0.0, &mut status) };
    f.check(status, "switching off scaling")?;
    // SAFETY: `fp` is the open handle of `f`; each buffer holds the `n` stored values.
    unsafe {
        match opts.bitpix {
            Bitpix::U8 => write_pixels(fp, sys::TBYTE, narrowed(&stored, |v| v as u8), &mut status),
            Bitpix::I16 => write_pixels(
                fp,
                sys::TSHORT,
                narrowed(&stored, |v| v as i16),
                &mut status,
            ),
            Bitpix::I32 => {
                write_pixels(fp, sys::TINT, narrowed(&stored, |v| v as i32), &mut status)
            }
            _ => write_pixels(fp, sys::TLONGLONG, stored, &mut status),
        }
    };
    f.check(status, "writing pixels")?;
    f.close()
}

fn narrowed<T>(stored: &[i64], to: fn(i64) -> T) -> Vec<T> {
    stored.iter().map(|&v| to(v)).collect()
}

/// Writes all of `pixels` into the current image HDU; `datatype` is cfitsio's code for `T`.
///
/// # Safety
/// `fp` is an open handle whose current HDU holds exactly `pixels.len()` values.
unsafe fn write_pixels<T>(
    fp: *mut sys::fitsfile,
    datatype: u32,
    mut pixels: Vec<T>,
    status: &mut c_int,
) -> c_int {
    let n = pixels.len() as sys::LONGLONG;
    // SAFETY: the caller's contract; `pixels` outlives the call.
    unsafe {
        sys::ffppr(
            fp,
            datatype as c_int,
            1,
            n,
            pixels.as_mut_ptr().cast(),
            status,
        )
    }
}

/// The stored integers of an integer image: round((v - BZERO) / BSCALE), BLANK where masked.
fn stored_values(
    target: &Path,
    image: &Image,
    opts: &WriteOptions,
    masked: &dyn Fn(usize) -> bool,
) -> Result<Vec<i64>, Error> {
    let bad = |reason: String| Error::BadWrite {
        path: target.to_path_buf(),
        reason,
    };
    let (lo, hi) = match opts.bitpix {
        Bitpix::U8 => (0i64, 255i64),
        Bitpix::I16 => (i16::MIN as i64, i16::MAX as i64),
        Bitpix::I32 => (i32::MIN as i64, i32::MAX as i64),
        _ => (i64::MIN, i64::MAX),
    };
    if let Some(b) = opts.blank
        && !(lo..=hi).contains(&b)
    {
        return Err(bad(format!(
            "BLANK {b} outside the range of BITPIX {}",
            opts.bitpix.code()
        )));
    }
    let mut out = Vec::with_capacity(image.data.len());
    for (k, &v) in image.data.iter().enumerate() {
        let (i, j) = (k % image.width, k / image.width);
        if masked(k) {
            out.push(opts.blank.unwrap_or_default());
            continue;
        }
        let s = ((v - opts.bzero) / opts.bscale).round();
        // i64::MAX as f64 rounds up to 2^63, so the upper test is strict.
        if !(s >= lo as f64 && (s < hi as f64 || (hi < i64::MAX && s == hi as f64))) {
            return Err(bad(format!(
                "pixel ({i}, {j}) = {v} does not fit BITPIX {} with BZERO {} BSCALE {}",
                opts.bitpix.code(),
                opts.bzero,
                opts.bscale
            )));
        }
        let s = s as i64;
        if opts.blank == Some(s) {
            return Err(bad(format!(
                "unmasked pixel ({i}, {j}) = {v} would be stored as BLANK {s}"
            )));
        }
        out.push(s);
    }
    Ok(out)
}

/// EXTNAMEs of image HDUs that hold pixel masks or quality bits, left out when looking for the
/// frame (TESS and Kepler target-pixel files: APERTURE; HST/JWST-style DQ; bad-pixel masks).
const MASK_EXTNAMES: [&str; 6] = ["APERTURE", "MASK", "BPM", "DQ", "BADPIX", "QUALITY"];

/// Reads the first 2-D image HDU that is not a pixel mask (`hdu = None`) or the chosen one,
/// with its header.
///
/// An HDU counts as a 2-D image when it is an image (plain or tile-compressed) with NAXIS >= 2,
/// NAXIS1, NAXIS2 > 0 and any further axes of length 1.
pub fn read_image(path: &Path, hdu: Option<HduSelector>) -> Result<(Image, Header), Error> {
    let mut f = Fits::open(path)?;
    let nhdu = f.num_hdus()?;
    let hdunum = match &hdu {
        None => {
            let mut found = None;
            let mut masks = Vec::new();
            for k in 1..=nhdu {
                f.move_to(k)?;
                if f.image_shape()?.is_err() {
                    continue;
                }
                // A target-pixel file's APERTURE (or a DQ/BPM extension) is an image of bits,
                // not of the sky: never the frame unless asked for by name or number.
                let name = f
                    .header(k)?
                    .get_str("EXTNAME")
                    .map(|n| n.trim().to_ascii_uppercase());
                match name {
                    Some(n) if MASK_EXTNAMES.contains(&n.as_str()) => {
                        masks.push(format!("#{} '{n}'", k - 1))
                    }
                    _ => {
                        found = Some(k);
                        break;
                    }
                }
            }
            found.ok_or_else(|| Error::NoImageHdu {
                path: path.to_path_buf(),
                masks,
            })?
        }
        Some(HduSelector::Index(i)) => {
            if *i >= nhdu as usize {
                return Err(Error::HduNotFound {
                    path: path.to_path_buf(),
                    hdu: format!("#{i} (the file has {nhdu})"),
                });
            }
            *i as c_int + 1
        }
        Some(HduSelector::Name(name)) => f.move_to_name(name)?,
    };
    f.move_to(hdunum)?;
    let (width, height) = f.image_shape()?.map_err(|detail| Error::NotAnImage {
        path: path.to_path_buf(),
        hdu: format!("#{}", hdunum - 1),
        detail,
    })?;
    let header = f.header(hdunum)?;
    let image = f.read_pixels(width, height)?;
    Ok((image, header))
}

/// Held for every cfitsio call. cfitsio's own `Fitsio_Lock` is a plain mutex until the first
/// open re-initialises it as a recursive one, so a thread already waiting on it then sleeps
/// forever (a run hung this way in CI); its error-message stack is also one for the whole
/// process, so one file's messages could be read as another's. Frames are read in parallel but
/// a read is milliseconds against seconds of centring, so one file at a time costs nothing.
static CFITSIO: Mutex<()> = Mutex::new(());

/// Every cfitsio user in the crate (this file and the catalogue's FITS tables) holds it.
pub(crate) fn cfitsio_lock() -> MutexGuard<'static, ()> {
    // The guarded state is cfitsio's, not the `()`: a panic elsewhere leaves nothing to repair.
    CFITSIO.lock().unwrap_or_else(|e| e.into_inner())
}

/// An open cfitsio file, closed on drop; it holds [`CFITSIO`] from open to close.
struct Fits {
    ptr: *mut sys::fitsfile,
    /// The path reported in errors.
    path: PathBuf,
    /// Declared last so that it is released after `drop` has closed the file.
    _lock: MutexGuard<'static, ()>,
}

impl Drop for Fits {
    fn drop(&mut self) {
        if !self.ptr.is_null() {
            let mut status = 0;
            // SAFETY: `self.ptr` is a handle cfitsio opened and nothing has closed yet (it is nulled after closing).
            unsafe { sys::ffclos(self.ptr, &mut status) };
        }
    }
}

fn c_path(path: &Path) -> Result<CString, Error> {
    CString::new(path.to_string_lossy().as_bytes()).map_err(|_| Error::NotFits {
        path: path.to_path_buf(),
        detail: "path contains a NUL byte".into(),
    })
}

impl Fits {
    fn open(path: &Path) -> Result<Self, Error> {
        if !path.is_file() {
            return Err(Error::NotFound {
                path: path.to_path_buf(),
            });
        }
        let c = c_path(path)?;
        let lock = cfitsio_lock();
        let mut ptr = ptr::null_mut();
        let mut status = 0;
        // Stale messages from earlier calls would otherwise show up as this file's detail.
        // SAFETY: clears cfitsio's global message stack; takes no arguments.
        unsafe { sys::ffcmsg() };
        // SAFETY: `c` is a NUL-terminated path that outlives the call; cfitsio writes the new handle into `ptr`, checked through `status` before use.
        unsafe { sys::ffdkopn(&mut ptr, c.as_ptr(), sys::READONLY as c_int, &mut status) };
        let f = Fits {
            ptr,
            path: path.to_path_buf(),
            _lock: lock,
        };
        f.check(status, "opening")?;
        Ok(f)
    }

    fn create(tmp: &Path, target: &Path) -> Result<Self, Error> {
        let c = c_path(tmp)?;
        let lock = cfitsio_lock();
        let mut ptr = ptr::null_mut();
        let mut status = 0;
        // SAFETY: `c` is a NUL-terminated path that outlives the call; cfitsio writes the new handle into `ptr`, checked through `status` before use.
        unsafe { sys::ffdkinit(&mut ptr, c.as_ptr(), &mut status) };
        let f = Fits {
            ptr,
            path: target.to_path_buf(),
            _lock: lock,
        };
        f.check(status, "creating")?;
        Ok(f)
    }

    fn close(mut self) -> Result<(), Error> {
        let mut status = 0;
        // SAFETY: `self.ptr` is a handle cfitsio opened and nothing has closed yet (it is nulled after closing).
        unsafe { sys::ffclos(self.ptr, &mut status) };
        self.ptr = ptr::null_mut();
        self.check(status, "closing")
    }

    fn check(&self, status: c_int, op: &str) -> Result<(), Error> {
        if status == 0 {
            return Ok(());
        }
        Err(translate(&self.path, op, status))
    }

    fn num_hdus(&mut self) -> Result<c_int, Error> {
        let mut n = 0;
        let mut status = 0;
        // SAFETY: `self.ptr` is an open cfitsio handle owned by `self`; every pointer passed is to a live local or buffer of the size cfitsio expects.
        unsafe { sys::ffthdu(self.ptr, &mut n, &mut status) };
        self.check(status, "counting HDUs")?;
        Ok(n)
    }

    /// Moves to HDU `k` (1-based, cfitsio's numbering).
    fn move_to(&mut self, k: c_int) -> Result<(), Error> {
        let mut status = 0;
        let mut t = 0;
        // SAFETY: `self.ptr` is an open cfitsio handle owned by `self`; every pointer passed is to a live local or buffer of the size cfitsio expects.
        unsafe { sys::ffmahd(self.ptr, k, &mut t, &mut status) };
        self.check(status, &format!("moving to HDU #{}", k - 1))
    }

    fn move_to_name(&mut self, name: &str) -> Result<c_int, Error> {
        let c = CString::new(name).map_err(|_| Error::HduNotFound {
            path: self.path.clone(),
            hdu: format!("{name:?}"),
        })?;
        let mut status = 0;
        // SAFETY: `self.ptr` is an open cfitsio handle owned by `self`; every pointer passed is to a live local or buffer of the size cfitsio expects.
        unsafe {
            sys::ffmnhd(
                self.ptr,
                sys::ANY_HDU,
                c.as_ptr() as *mut c_char,
                0,
                &mut status,
            )
        };
        if status == sys::BAD_HDU_NUM as c_int {
            return Err(Error::HduNotFound {
                path: self.path.clone(),
                hdu: format!("'{name}'"),
            });
        }
        self.check(status, &format!("moving to HDU '{name}'"))?;
        let mut k = 0;
        // SAFETY: `self.ptr` is an open cfitsio handle owned by `self`; every pointer passed is to a live local or buffer of the size cfitsio expects.
        unsafe { sys::ffghdn(self.ptr, &mut k) };
        Ok(k)
    }

    /// Width and height of the current HDU if it is a 2-D image, else why it is not.
    fn image_shape(&mut self) -> Result<Result<(usize, usize), String>, Error> {
        let mut status = 0;
        let mut t = 0;
        // SAFETY: `self.ptr` is an open cfitsio handle owned by `self`; every pointer passed is to a live local or buffer of the size cfitsio expects.
        unsafe { sys::ffghdt(self.ptr, &mut t, &mut status) };
        self.check(status, "reading the HDU type")?;
        if t != sys::IMAGE_HDU as c_int {
            return Ok(Err("it is a table".into()));
        }
        let mut naxis = 0;
        // SAFETY: `self.ptr` is an open cfitsio handle owned by `self`; every pointer passed is to a live local or buffer of the size cfitsio expects.
        unsafe { sys::ffgidm(self.ptr, &mut naxis, &mut status) };
        self.check(status, "reading NAXIS")?;
        if naxis < 2 {
            return Ok(Err(format!("NAXIS = {naxis}")));
        }
        let mut dims = vec![0 as sys::LONGLONG; naxis as usize];
        // SAFETY: `self.ptr` is an open cfitsio handle owned by `self`; every pointer passed is to a live local or buffer of the size cfitsio expects.
        unsafe { sys::ffgiszll(self.ptr, naxis, dims.as_mut_ptr(), &mut status) };
        self.check(status, "reading NAXISn")?;
        if dims[0] <= 0 || dims[1] <= 0 || dims[2..].iter().any(|&d| d != 1) {
            return Ok(Err(format!("axes {dims:?}")));
        }
        Ok(Ok((dims[0] as usize, dims[1] as usize)))
    }

    /// The current HDU's records and valued cards.
    fn hdu_cards(&mut self) -> Result<(Vec<Card>, Vec<String>), Error> {
        let mut status = 0;
        let (mut nexist, mut nmore) = (0, 0);
        // SAFETY: `self.ptr` is an open cfitsio handle owned by `self`; every pointer passed is to a live local or buffer of the size cfitsio expects.
        unsafe { sys::ffghsp(self.ptr, &mut nexist, &mut nmore, &mut status) };
        self.check(status, "reading the header size")?;
        let mut records = Vec::with_capacity(nexist as usize);
        let mut cards: Vec<Card> = Vec::new();
        let mut rec = [0 as c_char; 128];
        let mut name = [0 as c_char; 128];
        let mut value = [0 as c_char; 128];
        let mut comment = [0 as c_char; 128];
        for k in 1..=nexist {
            // SAFETY: `self.ptr` is an open cfitsio handle owned by `self`; every pointer passed is to a live local or buffer of the size cfitsio expects.
            unsafe { sys::ffgrec(self.ptr, k, rec.as_mut_ptr(), &mut status) };
            self.check(status, &format!("reading header record {k}"))?;
            let record = cstr(&rec);
            // SAFETY: `self.ptr` is an open cfitsio handle owned by `self`; every pointer passed is to a live local or buffer of the size cfitsio expects.
            unsafe {
                sys::ffgkyn(
                    self.ptr,
                    k,
                    name.as_mut_ptr(),
                    value.as_mut_ptr(),
                    comment.as_mut_ptr(),
                    &mut status,
                )
            };
            if status != 0 {
                // A record cfitsio cannot split (bad characters): keep it raw only.
                status = 0;
                // SAFETY: clears cfitsio's global message stack; takes no arguments.
                unsafe { sys::ffcmsg() };
                records.push(record);
                continue;
            }
            let key = cstr(&name).trim().to_ascii_uppercase();
            if key == "CONTINUE" {
                // Long-string continuation (FITS 4.0 section 4.2.1.2) of the previous card.
                if let Some(CardValue::Str(s)) = cards.last_mut().map(|c| &mut c.value)
                    && let Some(stripped) = s.strip_suffix('&')
                    && let Some(CardValue::Str(more)) = parse_value(record.get(8..).unwrap_or(""))
                {
                    *s = format!("{stripped}{more}");
                }
                records.push(record);
                continue;
            }
            if !key.is_empty()
                && !matches!(key.as_str(), "COMMENT" | "HISTORY")
                && !is_structural(&key)
                && let Some(v) = parse_value(&cstr(&value))
            {
                cards.push(Card {
                    key,
                    value: v,
                    comment: cstr(&comment).trim().to_string(),
                });
            }
            records.push(record);
        }
        Ok((cards, records))
    }

    /// The header of HDU `hdunum` (current), merged after the primary's when it inherits.
    fn header(&mut self, hdunum: c_int) -> Result<Header, Error> {
        let (cards, records) = self.hdu_cards()?;
        let mut status = 0;
        let mut bitpix = 0;
        // SAFETY: `self.ptr` is an open cfitsio handle owned by `self`; every pointer passed is to a live local or buffer of the size cfitsio expects.
        unsafe { sys::ffgidt(self.ptr, &mut bitpix, &mut status) };
        self.check(status, "reading BITPIX")?;
        // Scaling keywords are structural (not in `cards`), so they are taken from the records.
        let find = |key: &str| -> Option<CardValue> {
            records
                .iter()
                .find(|r| r.get(..8).map(str::trim_end) == Some(key) && r.get(8..10) == Some("= "))
                .and_then(|r| parse_value(strip_comment(&r[10..])))
        };
        let num = |key: &str| match find(key) {
            Some(CardValue::Float(v)) => Some(v),
            Some(CardValue::Int(v)) => Some(v as f64),
            _ => None,
        };
        let bzero = num("BZERO").unwrap_or(0.0);
        let bscale = num("BSCALE").unwrap_or(1.0);
        let blank = match find("ZBLANK").or_else(|| find("BLANK")) {
            Some(CardValue::Int(b)) if bitpix > 0 => Some(b),
            _ => None,
        };
        let inherit = cards
            .iter()
            .any(|c| c.key == "INHERIT" && c.value == CardValue::Bool(true));
        if hdunum == 1 {
            return Ok(Header::from_parts(
                cards, records, bitpix, bzero, bscale, blank,
            ));
        }
        self.move_to(1)?;
        let mut naxis = 0;
        // SAFETY: `self.ptr` is an open cfitsio handle owned by `self`; every pointer passed is to a live local or buffer of the size cfitsio expects.
        unsafe { sys::ffgidm(self.ptr, &mut naxis, &mut status) };
        self.check(status, "reading the primary NAXIS")?;
        let (mut all_cards, mut all_records) = if inherit || naxis == 0 {
            self.hdu_cards()?
        } else {
            (Vec::new(), Vec::new())
        };
        self.move_to(hdunum)?;
        all_cards.extend(cards);
        all_records.extend(records);
        Ok(Header::from_parts(
            all_cards,
            all_records,
            bitpix,
            bzero,
            bscale,
            blank,
        ))
    }

    fn read_pixels(&mut self, width: usize, height: usize) -> Result<Image, Error> {
        let n = width * height;
        let mut data = vec![0.0f64; n];
        let mut nul = vec![0 as c_char; n];
        let mut anynul = 0;
        let mut status = 0;
        // SAFETY: `self.ptr` is an open cfitsio handle owned by `self`; every pointer passed is to a live local or buffer of the size cfitsio expects.
        unsafe {
            sys::ffgpfd(
                self.ptr,
                1,
                1,
                n as sys::LONGLONG,
                data.as_mut_ptr(),
                nul.as_mut_ptr(),
                &mut anynul,
                &mut status,
            )
        };
        self.check(status, "reading pixels")?;
        let mut mask = vec![false; n];
        let mut any = false;
        for k in 0..n {
            if nul[k] != 0 || !data[k].is_finite() {
                mask[k] = true;
                data[k] = 0.0;
                any = true;
            }
        }
        if !any {
            mask.clear();
        }
        Ok(Image {
            width,
            height,
            data,
            mask,
        })
    }

    fn write_card(&mut self, c: &Card) -> Result<(), Error> {
        let key = CString::new(c.key.as_str()).unwrap_or_default();
        let comment = CString::new(c.comment.replace('\0', "")).unwrap_or_default();
        let mut status = 0;
        match &c.value {
            CardValue::Str(s) => {
                let v = CString::new(s.as_str()).unwrap_or_default();
                // SAFETY: `self.ptr` is an open cfitsio handle owned by `self`; every pointer passed is to a live local or buffer of the size cfitsio expects.
                unsafe {
                    sys::ffpkls(
                        self.ptr,
                        key.as_ptr(),
                        v.as_ptr(),
                        comment.as_ptr(),
                        &mut status,
                    )
                };
            }
            // SAFETY: `self.ptr` is an open cfitsio handle owned by `self`; every pointer passed is to a live local or buffer of the size cfitsio expects.
            CardValue::Int(i) => unsafe {
                sys::ffpkyj(self.ptr, key.as_ptr(), *i, comment.as_ptr(), &mut status);
            },
            // SAFETY: `self.ptr` is an open cfitsio handle owned by `self`; every pointer passed is to a live local or buffer of the size cfitsio expects.
            CardValue::Bool(b) => unsafe {
                sys::ffpkyl(
                    self.ptr,
                    key.as_ptr(),
                    *b as c_int,
                    comment.as_ptr(),
                    &mut status,
                );
            },
            CardValue::Float(v) => {
                // Formatted here so that every f64 reads back bit-identical.
                let rec = float_record(&c.key, *v, &c.comment);
                let r = CString::new(rec).unwrap_or_default();
                // SAFETY: `self.ptr` is an open cfitsio handle owned by `self`; every pointer passed is to a live local or buffer of the size cfitsio expects.
                unsafe { sys::ffprec(self.ptr, r.as_ptr(), &mut status) };
            }
        }
        self.check(status, &format!("writing keyword {}", c.key))
    }
}

/// An 80-character card for a float, with the shortest decimal that round-trips.
fn float_record(key: &str, v: f64, comment: &str) -> String {
    let mut s = format!("{v:?}");
    if let Some(pos) = s.find('e') {
        let (m, e) = s.split_at(pos);
        let m = if m.contains('.') {
            m.to_string()
        } else {
            format!("{m}.0")
        };
        s = format!("{m}E{}", &e[1..]);
    }
    let mut rec = if key.len() > 8 {
        format!("HIERARCH {key} = {s}")
    } else {
        format!("{key:<8}= {s:>20}")
    };
    if !comment.is_empty() {
        rec.push_str(" / ");
        rec.push_str(comment);
    }
    rec.chars().take(80).collect()
}

/// The value part of a card's value field (before any `/ comment` outside quotes).
fn strip_comment(field: &str) -> &str {
    let mut in_str = false;
    for (i, ch) in field.char_indices() {
        match ch {
            '\'' => in_str = !in_str,
            '/' if !in_str => return &field[..i],
            _ => {}
        }
    }
    field
}

fn cstr(buf: &[c_char]) -> String {
    // SAFETY: `fp` is the open handle of `f`; buffers passed hold `n` elements (or the named fixed size) and outlive the call.
    unsafe { CStr::from_ptr(buf.as_ptr()) }
        .to_string_lossy()
        .into_owned()
}

/// cfitsio's status text plus the most recent message of its error stack (the detail).
fn translate(path: &Path, op: &str, status: c_int) -> Error {
    let mut text = [0 as c_char; 96];
    // SAFETY: cfitsio writes at most 31 characters and a NUL into the 96-byte buffer; the caller holds `CFITSIO`.
    unsafe { sys::ffgerr(status, text.as_mut_ptr()) };
    let text = cstr(&text);
    let mut msgs = Vec::new();
    let mut m = [0 as c_char; 96];
    // SAFETY: cfitsio writes at most 80 characters and a NUL into the 96-byte buffer; the caller holds `CFITSIO`.
    while unsafe { sys::ffgmsg(m.as_mut_ptr()) } != 0 {
        msgs.push(cstr(&m));
    }
    let detail = msgs
        .into_iter()
        .find(|s| !s.trim().is_empty())
        .map(|s| format!("{text}: {}", s.trim().trim_end_matches(':')))
        .unwrap_or(text.clone());
    let path = path.to_path_buf();
    match status as u32 {
        sys::FILE_NOT_OPENED if !path.exists() => Error::NotFound { path },
        sys::END_OF_FILE | sys::READ_ERROR | sys::NO_END | 254 | 255 => Error::Truncated {
            path,
            detail: format!("{op}: {detail}"),
        },
        252 | 221 | 225 => Error::NotFits { path, detail },
        _ => Error::Fits {
            path,
            op: op.to_string(),
            code: status,
            message: detail,
        },
    }
}
