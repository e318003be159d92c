//! Typed errors of mesh input, scene description and grid building.

use std::fmt;
use std::path::PathBuf;

/// Where in a file a problem was found.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Location {
    /// 1-based line of a text file.
    Line(usize),
    /// 0-based byte offset of a binary file.
    Byte(u64),
    /// No finer position applies.
    Whole,
}

impl fmt::Display for Location {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Location::Line(l) => write!(f, "line {l}"),
            Location::Byte(b) => write!(f, "byte {b}"),
            Location::Whole => Ok(()),
        }
    }
}

/// An error reading or validating a mesh. Every variant names its source
/// (a path, or a generator / in-memory name).
#[derive(Debug)]
pub enum MeshError {
    /// The file could not be read.
    Io {
        /// File.
        path: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
    /// The file is malformed.
    Parse {
        /// File.
        path: PathBuf,
        /// Where.
        at: Location,
        /// What is wrong.
        message: String,
    },
    /// The file's extension names no format we read.
    UnknownFormat {
        /// File.
        path: PathBuf,
    },
    /// A vertex coordinate is NaN or infinite.
    NonFinite {
        /// Mesh source.
        source_name: String,
        /// Vertex index.
        vertex: usize,
    },
    /// The mesh has no triangle left after dropping degenerate ones.
    Empty {
        /// Mesh source.
        source_name: String,
    },
    /// An edge is not shared by exactly two triangles.
    NotClosed {
        /// Mesh source.
        source_name: String,
        /// The edge's end points.
        edge: [[f64; 3]; 2],
        /// How many triangles use it.
        uses: usize,
    },
    /// Two triangles traverse a shared edge in the same direction.
    InconsistentOrientation {
        /// Mesh source.
        source_name: String,
        /// The edge's end points.
        edge: [[f64; 3]; 2],
    },
    /// The closed mesh encloses no volume.
    ZeroVolume {
        /// Mesh source.
        source_name: String,
    },
    /// The mesh's coordinates are so large that its volume is not a finite
    /// number.
    VolumeOverflow {
        /// Mesh source.
        source_name: String,
        /// The largest coordinate's magnitude.
        largest: f64,
    },
}

impl fmt::Display for MeshError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            MeshError::Io { path, source } => write!(f, "{}: {source}", path.display()),
            MeshError::Parse { path, at, message } => match at {
                Location::Whole => write!(f, "{}: {message}", path.display()),
                at => write!(f, "{}: {at}: {message}", path.display()),
            },
            MeshError::UnknownFormat { path } => write!(
                f,
                "{}: unknown mesh format (expected .stl, .ply, .obj, .gltf or .glb)",
                path.display()
            ),
            MeshError::NonFinite { source_name, vertex } => {
                write!(f, "{source_name}: vertex {vertex} has a non-finite coordinate")
            }
            MeshError::Empty { source_name } => {
                write!(f, "{source_name}: no non-degenerate triangle")
            }
            MeshError::NotClosed { source_name, edge, uses } => write!(
                f,
                "{source_name}: mesh is not closed: edge {:?}-{:?} is used by {uses} triangle(s), expected 2",
                edge[0], edge[1]
            ),
            MeshError::InconsistentOrientation { source_name, edge } => write!(
                f,
                "{source_name}: inconsistently oriented: edge {:?}-{:?} is traversed twice in the same direction",
                edge[0], edge[1]
            ),
            MeshError::ZeroVolume { source_name } => {
                write!(f, "{source_name}: closed mesh encloses zero volume")
            }
            MeshError::VolumeOverflow {
                source_name,
                largest,
            } => write!(
                f,
                "{source_name}: coordinates up to {largest:e} are too large: the enclosed volume overflows f64"
            ),
        }
    }
}

/// The message names the cause (an I/O error's text included), so
/// `source` is `None`: a chain of contexts prints it once.
impl std::error::Error for MeshError {}

/// An error in a scene description or a generator specification.
#[derive(Debug)]
pub enum SceneError {
    /// A mesh of the scene failed to load or validate.
    Mesh(MeshError),
    /// The scene file could not be read.
    Io {
        /// File.
        path: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
    /// The scene file is malformed.
    Parse {
        /// File.
        path: PathBuf,
        /// What is wrong (with line and column from the TOML parser).
        message: String,
    },
    /// A generator spec such as `menger:5` is malformed or out of range.
    BadGenerator {
        /// The spec as given.
        spec: String,
        /// What is wrong.
        message: String,
    },
    /// A glob matched no file.
    NoMatch {
        /// The pattern.
        pattern: String,
    },
    /// The scene has too many triangles for 32-bit triangle ids.
    TooManyTriangles,
}

impl fmt::Display for SceneError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SceneError::Mesh(e) => e.fmt(f),
            SceneError::Io { path, source } => write!(f, "{}: {source}", path.display()),
            SceneError::Parse { path, message } => write!(f, "{}: {message}", path.display()),
            SceneError::BadGenerator { spec, message } => {
                write!(f, "bad scene generator `{spec}`: {message}")
            }
            SceneError::NoMatch { pattern } => write!(f, "`{pattern}` matches no file"),
            SceneError::TooManyTriangles => write!(f, "more than 2^32-1 triangles in the scene"),
        }
    }
}

/// The message names the cause (an I/O error's text included), so
/// `source` is `None`: a chain of contexts prints it once.
impl std::error::Error for SceneError {}

impl From<MeshError> for SceneError {
    fn from(e: MeshError) -> Self {
        SceneError::Mesh(e)
    }
}

/// An error building the grid.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum GridError {
    /// A requested resolution has a zero axis or too many cells.
    BadResolution {
        /// What was asked.
        dims: [u32; 3],
        /// Why it cannot be built.
        message: String,
    },
    /// More cell references than a 32-bit index can address.
    TooManyReferences {
        /// How many there would be.
        refs: u64,
    },
    /// The stock has an empty or non-finite bounding box.
    BadBounds,
}

impl fmt::Display for GridError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            GridError::BadResolution { dims, message } => {
                write!(f, "grid resolution {dims:?}: {message}")
            }
            GridError::TooManyReferences { refs } => write!(
                f,
                "{refs} cell references exceed the 32-bit limit; use a coarser grid"
            ),
            GridError::BadBounds => write!(f, "stock bounding box is empty or not finite"),
        }
    }
}

impl std::error::Error for GridError {}
