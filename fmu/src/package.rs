//! The `.fmu` archives: `modelDescription.xml` and the shared library under
//! `binaries/<platform>/<modelIdentifier>.{so,dll}`, one per platform it was built for.

use std::io::Write;
use std::path::{Path, PathBuf};

use zip::write::SimpleFileOptions;

use crate::model::Model;
use crate::xml::{FmiVersion, model_description};

/// Why the FMUs could not be packaged.
#[derive(Debug, thiserror::Error)]
pub enum PackageError {
    /// The zip library refused.
    #[error("writing the archive")]
    Zip(#[from] zip::result::ZipError),
    /// Writing into the archive in memory failed.
    #[error("writing the archive")]
    Archive(#[from] std::io::Error),
    /// Two libraries were given for one platform.
    #[error("two libraries for {0}")]
    TwoLibraries(&'static str),
    /// No library at all.
    #[error("no library to package")]
    NoLibrary,
    /// A platform's library could not be read.
    #[error(
        "reading the {platform} FMU library {} (build it: cargo build -p tramline-fmu)",
        path.display()
    )]
    Library {
        /// The platform's name.
        platform: &'static str,
        /// The library.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// An output file or folder could not be written.
    #[error("{doing} {}", path.display())]
    Output {
        /// "creating", "writing".
        doing: &'static str,
        /// The file or folder.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
}

type Result<T, E = PackageError> = std::result::Result<T, E>;

fn output<'a>(
    doing: &'static str,
    path: &'a Path,
) -> impl FnOnce(std::io::Error) -> PackageError + 'a {
    move |source| PackageError::Output {
        doing,
        path: path.to_path_buf(),
        source,
    }
}

/// A platform an FMU can carry a binary for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Platform {
    /// Linux on x86-64 (the build machine's own).
    X86_64Linux,
    /// Windows on x86-64 (built with mingw-w64: `x86_64-pc-windows-gnu`).
    X86_64Windows,
    /// Linux on 64-bit ARM (`aarch64-unknown-linux-gnu`).
    Aarch64Linux,
}

impl Platform {
    /// Every platform, in the order the archive lists them.
    pub const ALL: [Platform; 3] = [
        Platform::X86_64Linux,
        Platform::X86_64Windows,
        Platform::Aarch64Linux,
    ];

    /// The platform of a Rust target triple.
    pub fn from_triple(triple: &str) -> Option<Self> {
        match triple {
            "x86_64-unknown-linux-gnu" => Some(Self::X86_64Linux),
            "x86_64-pc-windows-gnu" | "x86_64-pc-windows-msvc" => Some(Self::X86_64Windows),
            "aarch64-unknown-linux-gnu" => Some(Self::Aarch64Linux),
            _ => None,
        }
    }

    /// The Rust target triple this platform's library is built for.
    pub fn triple(self) -> &'static str {
        match self {
            Self::X86_64Linux => "x86_64-unknown-linux-gnu",
            Self::X86_64Windows => "x86_64-pc-windows-gnu",
            Self::Aarch64Linux => "aarch64-unknown-linux-gnu",
        }
    }

    /// The shared library's file name as cargo writes it for this platform.
    pub fn library_file(self) -> &'static str {
        match self {
            Self::X86_64Windows => "tramline_fmu.dll",
            Self::X86_64Linux | Self::Aarch64Linux => "libtramline_fmu.so",
        }
    }

    /// The folder under `binaries/` for `version`. FMI 3 names every platform
    /// (`<arch>-<system>`); FMI 2 only `linux64`, `win64` and their kin, so its ARM binary
    /// takes the FMI 3 name, `aarch64-linux`, as FMI 2.0.4's importers that know ARM look for it
    /// (FMPy 0.3 does not: under FMI 2 it looks in `linux64` on any 64-bit Linux).
    pub fn dir(self, version: FmiVersion) -> &'static str {
        match (self, version) {
            (Self::X86_64Linux, FmiVersion::V2) => "linux64",
            (Self::X86_64Linux, FmiVersion::V3) => "x86_64-linux",
            (Self::X86_64Windows, FmiVersion::V2) => "win64",
            (Self::X86_64Windows, FmiVersion::V3) => "x86_64-windows",
            (Self::Aarch64Linux, _) => "aarch64-linux",
        }
    }

    /// The shared library's file extension.
    pub fn extension(self) -> &'static str {
        match self {
            Self::X86_64Windows => "dll",
            Self::X86_64Linux | Self::Aarch64Linux => "so",
        }
    }

    /// The FMI 3 platform tuple, as the packager reports it.
    pub fn name(self) -> &'static str {
        self.dir(FmiVersion::V3)
    }
}

/// One platform's shared library, deflated once for the four FMUs.
pub struct Binary {
    /// Where it runs.
    pub platform: Platform,
    /// The library.
    pub library: CompressedLibrary,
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

/// The FMU archive of `model` for `version` with `binaries` (one per platform).
///
/// # Errors
///
/// When the archive cannot be written.
pub fn fmu_bytes(model: Model, version: FmiVersion, binaries: &mut [Binary]) -> Result<Vec<u8>> {
    let mut zip = zip::ZipWriter::new(std::io::Cursor::new(Vec::new()));
    let deflate = SimpleFileOptions::default()
        .compression_method(zip::CompressionMethod::Deflated)
        .unix_permissions(0o644);
    zip.start_file("modelDescription.xml", deflate)?;
    zip.write_all(model_description(model, version).as_bytes())?;
    zip.add_directory("binaries/", deflate)?;
    for b in binaries.iter_mut() {
        let dir = b.platform.dir(version);
        zip.add_directory(format!("binaries/{dir}/"), deflate)?;
        let file = b.library.0.by_index_raw(0)?;
        zip.raw_copy_file_rename(
            file,
            format!(
                "binaries/{dir}/{}.{}",
                model.identifier(),
                b.platform.extension()
            ),
        )?;
    }
    zip.add_directory("documentation/", deflate)?;
    zip.start_file("documentation/fmu.md", deflate)?;
    zip.write_all(crate::xml::docs_page().as_bytes())?;
    Ok(zip.finish()?.into_inner())
}

/// Writes the four FMUs into `out` with the libraries at `libraries` (one per platform, no
/// platform twice); returns their paths.
///
/// # Errors
///
/// When a library cannot be read, a platform comes twice or a file cannot be written.
pub fn write_all(libraries: &[(Platform, PathBuf)], out: &Path) -> Result<Vec<PathBuf>> {
    let mut binaries = Vec::new();
    for (platform, path) in libraries {
        if binaries.iter().any(|b: &Binary| b.platform == *platform) {
            return Err(PackageError::TwoLibraries(platform.name()));
        }
        let lib = std::fs::read(path).map_err(|source| PackageError::Library {
            platform: platform.name(),
            path: path.clone(),
            source,
        })?;
        binaries.push(Binary {
            platform: *platform,
            library: CompressedLibrary::new(&lib)?,
        });
    }
    if binaries.is_empty() {
        return Err(PackageError::NoLibrary);
    }
    std::fs::create_dir_all(out).map_err(output("creating", out))?;
    let mut written = Vec::new();
    for version in [FmiVersion::V2, FmiVersion::V3] {
        for model in Model::ALL {
            let path = out.join(fmu_file_name(model, version));
            let bytes = fmu_bytes(model, version, &mut binaries)?;
            let tmp = path.with_extension("fmu.tmp");
            std::fs::write(&tmp, bytes).map_err(output("writing", &tmp))?;
            std::fs::rename(&tmp, &path).map_err(output("writing", &path))?;
            written.push(path);
        }
    }
    Ok(written)
}
