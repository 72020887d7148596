//! # memory
//!
//! IOL's object database, in place of iCub's objectsPropertiesCollector (OPC): objects with
//! ids handed out from 0 and never reused, each a list of named properties whose values are
//! any Bottle value, queried with `ask` conditions. [`database`] holds the objects,
//! [`query`] the `ask` conditions, [`store`] the RON file they persist in, [`rpc`] parses
//! OPC's words and [`module`] adapts it all to the module runtime.
//!
//! ```
//! use iolite_memory::{Database, query::{Condition, Op, Query}};
//! use iolite_ports::Value;
//!
//! let mut db = Database::new();
//! let octopus = db.add(vec![("name".into(), "octopus".into()), ("size".into(), Value::Float(0.08))])?;
//! let _car = db.add(vec![("name".into(), "car".into()), ("size".into(), Value::Float(0.15))])?;
//! let small = Query::AnyOf(vec![vec![Condition::new("size", Op::Lt, Value::Float(0.1))]]);
//! assert_eq!(db.ask(&small), vec![octopus]);
//! assert_eq!(octopus, 0);
//! # Ok::<(), iolite_memory::DbError>(())
//! ```

pub mod database;
pub mod module;
pub mod query;
pub mod rpc;
pub mod store;

pub use database::{Database, DbError, Id, Property};
pub use module::{MemoryModule, MemorySettings};
pub use store::StoreError;
