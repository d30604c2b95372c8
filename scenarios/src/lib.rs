//! Scenario files for agrifleet: what field the fleet flies over, what is in it, what
//! the fleet is and what it must do, and how the planners are tuned.
//!
//! - [`Scenario`]: a loaded, validated scenario. [`Scenario::load`] reads a TOML file,
//!   [`Scenario::parse`] reads text; [`Scenario::known_field`] and
//!   [`Scenario::true_field`] build the coordinator's field and the simulator's world
//!   (the same rasterisation, plus hidden obstacles and unknown events in the true one).
//! - [`config`]: the plain configuration it carries ([`Fleet`], [`Mission`],
//!   [`PlannerConfig`], [`TransportConfig`], ...), for the coordinator and agents to
//!   map onto their own parameter types.
//! - [`ScenarioError`]: every way a file can be wrong, naming the file, the key as a
//!   dotted path, the line and the fault.
//! - [`shipped`]: the numbered scenario files embedded in the binary, small to large;
//!   [`default_scenario`] is the small orchard.
//! - [`Summary`]: the key figures `agrifleet check` prints.
//! - [`GeoReference`]: where the field frame sits on the earth (WGS84 lon/lat to
//!   field metres and back), from `[field.geo]` or a GeoJSON field
//!   ([`Scenario::geo`]); [`GeoField`]: a GeoJSON FeatureCollection (boundary,
//!   obstacles, hidden obstacles, zones) projected into field metres, as
//!   `field.geojson` loads it and `agrifleet import` writes it out.
//!
//! The file format is documented key by key in `scenarios/README.md`.
//!
//! ```
//! use scenarios::Scenario;
//! let text = r#"
//!     name = "tiny"
//!     [field]
//!     width_m = 20.0
//!     height_m = 10.0
//!     cell_size_m = 1.0
//!     [[obstacles]]
//!     name = "shed"
//!     shape = "rect"
//!     min = [8.0, 4.0]
//!     max = [12.0, 6.0]
//!     [fleet]
//!     count = 1
//!     swath_width_m = 4.0
//!     [mission]
//!     kind = "coverage"
//! "#;
//! let s = Scenario::parse(text, "tiny.toml").expect("a valid scenario");
//! assert_eq!(s.field().width_cells, 20);
//! assert_eq!(s.known_base().free_count(), 200 - 8);
//! assert_eq!(s.fleet().starts.len(), 1);
//!
//! let bad = text.replace("swath_width_m = 4.0", "swath_width_m = -2.0");
//! let err = Scenario::parse(&bad, "tiny.toml").unwrap_err();
//! assert_eq!(err.to_string(), "tiny.toml:14: key fleet.swath_width_m: must be positive, got -2");
//! assert_eq!((err.key(), err.line()), (Some("fleet.swath_width_m"), Some(14)));
//! ```
#![deny(missing_docs)]

mod boundary;
pub mod config;
mod error;
mod file;
mod geo;
mod geojson_field;
mod picture;
mod resolve;
mod scenario;
mod shape;
mod shipped;
mod summary;
mod world;

pub use crate::geo::GeoReference;
pub use config::{
    EgaConfig, EnergyParams, Environment, FieldSpec, FitnessWeights, Fleet, IdStarConfig, Mission,
    MissionKind, PartitionConfig, PlannerConfig, RefineConfig, TransportConfig, TransportKind,
};
pub use error::{GeoJsonFault, ScenarioError};
pub use geojson_field::{GeoFeature, GeoFeatureKind, GeoField};
pub use resolve::{
    MAX_CELL_SIZE_M, MAX_CELLS, MAX_FOOTPRINT_WORK, MAX_RASTER_WORK, MAX_UAVS, MIN_SWATH_CELLS,
    MIN_TURN_DEG,
};
pub use scenario::{Event, MAX_FILE_BYTES, Obstacle, Scenario, Zone, ZoneKind};
pub use shipped::{DEFAULT_SCENARIO, ShippedScenario, default_scenario, find_shipped, shipped};
pub use summary::{EventCount, Summary};
