//! The `.fmu` archives: `modelDescription.xml` and the shared library under
//! `binaries/<platform>/<modelIdentifier>.so`.

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use zip::write::SimpleFileOptions;

use crate::model::Model;
use crate::xml::{FmiVersion, model_description};

/// The platform folder of the binary for `version` (Linux x86-64).
pub fn platform_dir(version: FmiVersion) -> &'static str {
    match version {
        FmiVersion::V2 => "linux64",
        FmiVersion::V3 => "x86_64-linux",
    }
}

/// The file name of the FMU of `model` for `version`.
pub fn fmu_file_name(model: Model, version: FmiVersion) -> String {
    match version {
        FmiVersion::V2 => format!("{}.fmu", model.identifier()),
        FmiVersion::V3 => format!("{}_fmi3.fmu", model.identifier()),
    }
}

/// The shared library deflated once, to be copied into every FMU without compressing it again
/// (a debug build of the packager is slow at deflating a 20 MB debug library).
pub struct CompressedLibrary(zip::ZipArchive<std::io::Cursor<Vec<u8>>>);

impl CompressedLibrary {
    /// Deflates `library` (the bytes of `libtramline_fmu.so`).
    ///
    /// # Errors
    ///
    /// When the archive cannot be written.
    pub fn new(library: &[u8]) -> Result<Self> {
        Self::with_method(library, zip::CompressionMethod::Deflated)
    }

    /// `library` stored uncompressed (quick to write and read: for tests).
    ///
    /// # Errors
    ///
    /// When the archive cannot be written.
    pub fn stored(library: &[u8]) -> Result<Self> {
        Self::with_method(library, zip::CompressionMethod::Stored)
    }

    fn with_method(library: &[u8], method: zip::CompressionMethod) -> Result<Self> {
        let mut zip = zip::ZipWriter::new(std::io::Cursor::new(Vec::new()));
        let options = SimpleFileOptions::default()
            .compression_method(method)
            .unix_permissions(0o755);
        zip.start_file("library.so", options)?;
        zip.write_all(library)?;
        let bytes = zip.finish()?.into_inner();
        Ok(Self(zip::ZipArchive::new(std::io::Cursor::new(bytes))?))
    }
}

/// The FMU archive of `model` for `version` with `library` as its binary.
///
/// # Errors
///
/// When the archive cannot be written.
pub fn fmu_bytes(
    model: Model,
    version: FmiVersion,
    library: &mut CompressedLibrary,
) -> Result<Vec<u8>> {
    let mut zip = zip::ZipWriter::new(std::io::Cursor::new(Vec::new()));
    let deflate = SimpleFileOptions::default()
        .compression_method(zip::CompressionMethod::Deflated)
        .unix_permissions(0o644);
    zip.start_file("modelDescription.xml", deflate)?;
    zip.write_all(model_description(model, version).as_bytes())?;
    zip.add_directory("binaries/", deflate)?;
    let dir = platform_dir(version);
    zip.add_directory(format!("binaries/{dir}/"), deflate)?;
    let binary = library.0.by_index_raw(0)?;
    zip.raw_copy_file_rename(binary, format!("binaries/{dir}/{}.so", model.identifier()))?;
    zip.add_directory("documentation/", deflate)?;
    zip.start_file("documentation/fmu.md", deflate)?;
    zip.write_all(crate::xml::docs_page().as_bytes())?;
    Ok(zip.finish()?.into_inner())
}

/// Writes the four FMUs into `out` with the library at `library`; returns their paths.
///
/// # Errors
///
/// When the library cannot be read or a file cannot be written.
pub fn write_all(library: &Path, out: &Path) -> Result<Vec<PathBuf>> {
    let lib = std::fs::read(library).with_context(|| {
        format!(
            "reading the FMU library {} (build it: cargo build -p tramline-fmu)",
            library.display()
        )
    })?;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let mut lib = CompressedLibrary::new(&lib)?;
    let mut written = Vec::new();
    for version in [FmiVersion::V2, FmiVersion::V3] {
        for model in Model::ALL {
            let path = out.join(fmu_file_name(model, version));
            let bytes = fmu_bytes(model, version, &mut lib)?;
            let tmp = path.with_extension("fmu.tmp");
            std::fs::write(&tmp, bytes).with_context(|| format!("writing {}", tmp.display()))?;
            std::fs::rename(&tmp, &path).with_context(|| format!("writing {}", path.display()))?;
            written.push(path);
        }
    }
    Ok(written)
}
