//! The objects and their properties, as OPC keeps them: every object has an id, handed out
//! from 0 in order and never reused (not even after `del (all)`), and a list of named
//! properties in the order they were first given.

use std::collections::BTreeMap;

use iolite_ports::Value;

use crate::query::Query;

/// An object's id, as it travels on the wire: `(id N)`, N from 0.
pub type Id = i64;

/// One property: its name and its value (any Bottle value).
pub type Property = (String, Value);

/// The property name that holds an object's id: it is never stored, and no request may add,
/// set or remove it.
pub const ID: &str = "id";

/// What the database refused to do.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum DbError {
    /// No object has this id (it was never handed out, or the object was deleted).
    #[error("unknown id {0}")]
    UnknownId(Id),
    /// A request named the reserved property `id` as one to add, set or remove.
    #[error("\"id\" is reserved: it cannot be added, set or removed")]
    ReservedId,
    /// Every id up to the largest one has been handed out.
    #[error("no ids left")]
    Full,
}

/// The object database.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Database {
    next_id: Id,
    objects: BTreeMap<Id, Vec<Property>>,
}

/// Refuses `id` among `names`.
fn check_not_reserved<'a>(mut names: impl Iterator<Item = &'a str>) -> Result<(), DbError> {
    if names.any(|n| n == ID) {
        return Err(DbError::ReservedId);
    }
    Ok(())
}

/// Replaces the property of the same name in `props`, or appends it.
fn put(props: &mut Vec<Property>, (name, value): Property) {
    match props.iter_mut().find(|(n, _)| *n == name) {
        Some(slot) => slot.1 = value,
        None => props.push((name, value)),
    }
}

impl Database {
    /// An empty database whose first object gets id 0.
    pub fn new() -> Self {
        Self::default()
    }

    /// A database made of parts read back from a file; the caller has checked that every id
    /// is below `next_id` and that no object holds an `id` property.
    pub(crate) fn from_parts(next_id: Id, objects: BTreeMap<Id, Vec<Property>>) -> Self {
        Self { next_id, objects }
    }

    /// The id the next [`Database::add`] hands out.
    pub fn next_id(&self) -> Id {
        self.next_id
    }

    /// How many objects there are.
    pub fn len(&self) -> usize {
        self.objects.len()
    }

    /// Whether there are no objects.
    pub fn is_empty(&self) -> bool {
        self.objects.is_empty()
    }

    /// Every object with its properties, by increasing id.
    pub fn objects(&self) -> impl Iterator<Item = (Id, &[Property])> {
        self.objects.iter().map(|(id, p)| (*id, p.as_slice()))
    }

    /// Adds an object and returns its new id. A property given twice keeps the later value.
    ///
    /// # Errors
    /// [`DbError::ReservedId`] when `props` holds `id` (nothing is added);
    /// [`DbError::Full`] when the ids ran out.
    pub fn add(&mut self, props: Vec<Property>) -> Result<Id, DbError> {
        check_not_reserved(props.iter().map(|(n, _)| n.as_str()))?;
        let id = self.next_id;
        self.next_id = id.checked_add(1).ok_or(DbError::Full)?;
        let mut object = Vec::with_capacity(props.len());
        for p in props {
            put(&mut object, p);
        }
        self.objects.insert(id, object);
        Ok(id)
    }

    /// The properties of object `id`, in the order they were first given.
    ///
    /// # Errors
    /// [`DbError::UnknownId`].
    pub fn get(&self, id: Id) -> Result<&[Property], DbError> {
        self.objects
            .get(&id)
            .map(Vec::as_slice)
            .ok_or(DbError::UnknownId(id))
    }

    /// Adds the properties to object `id`, replacing those of the same name.
    ///
    /// # Errors
    /// [`DbError::UnknownId`]; [`DbError::ReservedId`] when `props` holds `id`. Either way
    /// the object is left as it was.
    pub fn set(&mut self, id: Id, props: Vec<Property>) -> Result<(), DbError> {
        check_not_reserved(props.iter().map(|(n, _)| n.as_str()))?;
        let object = self.objects.get_mut(&id).ok_or(DbError::UnknownId(id))?;
        for p in props {
            put(object, p);
        }
        Ok(())
    }

    /// Removes object `id`; its id is not handed out again.
    ///
    /// # Errors
    /// [`DbError::UnknownId`].
    pub fn remove(&mut self, id: Id) -> Result<(), DbError> {
        self.objects
            .remove(&id)
            .map(drop)
            .ok_or(DbError::UnknownId(id))
    }

    /// Removes the named properties of object `id`; names it does not have are ignored.
    ///
    /// # Errors
    /// [`DbError::UnknownId`]; [`DbError::ReservedId`] when `names` holds `id` (nothing is
    /// removed).
    pub fn remove_props(&mut self, id: Id, names: &[String]) -> Result<(), DbError> {
        check_not_reserved(names.iter().map(String::as_str))?;
        let object = self.objects.get_mut(&id).ok_or(DbError::UnknownId(id))?;
        object.retain(|(n, _)| !names.contains(n));
        Ok(())
    }

    /// Removes every object. Ids go on from where they were.
    pub fn clear(&mut self) {
        self.objects.clear();
    }

    /// The ids of the objects that match `query`, increasing.
    pub fn ask(&self, query: &Query) -> Vec<Id> {
        self.objects
            .iter()
            .filter(|(id, props)| query.matches(**id, props))
            .map(|(id, _)| *id)
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::query::{Condition, Op};

    fn prop(name: &str, value: impl Into<Value>) -> Property {
        (name.to_owned(), value.into())
    }

    #[test]
    fn add_get_set_del_round_trip() {
        let mut db = Database::new();
        let a = db
            .add(vec![prop("name", "octopus"), prop("x", 0.1)])
            .unwrap();
        let b = db.add(vec![prop("name", "car")]).unwrap();
        assert_eq!((a, b), (0, 1));
        assert_eq!(
            db.get(a).unwrap(),
            &[prop("name", "octopus"), prop("x", 0.1)]
        );

        db.set(a, vec![prop("x", 0.2), prop("seen", 3)]).unwrap();
        assert_eq!(
            db.get(a).unwrap(),
            &[prop("name", "octopus"), prop("x", 0.2), prop("seen", 3)]
        );

        db.remove_props(a, &["x".into(), "absent".into()]).unwrap();
        assert_eq!(
            db.get(a).unwrap(),
            &[prop("name", "octopus"), prop("seen", 3)]
        );

        db.remove(a).unwrap();
        assert_eq!(db.get(a), Err(DbError::UnknownId(a)));
        assert_eq!(db.len(), 1);
        assert_eq!(db.objects().map(|(id, _)| id).collect::<Vec<_>>(), [b]);
    }

    #[test]
    fn a_property_given_twice_keeps_the_later_value() {
        let mut db = Database::new();
        let id = db
            .add(vec![prop("p", 1), prop("q", 2), prop("p", 3)])
            .unwrap();
        assert_eq!(db.get(id).unwrap(), &[prop("p", 3), prop("q", 2)]);
    }

    #[test]
    fn ids_are_never_reused() {
        let mut db = Database::new();
        for _ in 0..3 {
            db.add(Vec::new()).unwrap();
        }
        db.remove(2).unwrap();
        assert_eq!(db.add(Vec::new()).unwrap(), 3);
        db.clear();
        assert!(db.is_empty());
        assert_eq!(db.add(Vec::new()).unwrap(), 4);
        assert_eq!(db.next_id(), 5);
    }

    #[test]
    fn unknown_ids_are_errors() {
        let mut db = Database::new();
        db.add(Vec::new()).unwrap();
        assert_eq!(db.get(7), Err(DbError::UnknownId(7)));
        assert_eq!(db.set(-1, vec![prop("p", 1)]), Err(DbError::UnknownId(-1)));
        assert_eq!(db.remove(7), Err(DbError::UnknownId(7)));
        assert_eq!(db.remove_props(7, &[]), Err(DbError::UnknownId(7)));
    }

    #[test]
    fn id_is_reserved() {
        let mut db = Database::new();
        assert_eq!(db.add(vec![prop("id", 5)]), Err(DbError::ReservedId));
        assert_eq!(db.next_id(), 0, "a refused add hands out no id");
        let id = db.add(vec![prop("p", 1)]).unwrap();
        assert_eq!(
            db.set(id, vec![prop("p", 2), prop("id", 9)]),
            Err(DbError::ReservedId)
        );
        assert_eq!(
            db.get(id).unwrap(),
            &[prop("p", 1)],
            "a refused set changes nothing"
        );
        assert_eq!(
            db.remove_props(id, &["id".into()]),
            Err(DbError::ReservedId)
        );
    }

    #[test]
    fn ids_run_out_cleanly() {
        let mut db = Database::from_parts(Id::MAX, BTreeMap::new());
        assert_eq!(db.add(Vec::new()), Err(DbError::Full));
        assert!(db.is_empty());
    }

    #[test]
    fn ask_combines_conditions() {
        let mut db = Database::new();
        let objects = [
            ("octopus", 0.08, "toy"),
            ("car", 0.15, "toy"),
            ("cup", 0.09, "kitchen"),
        ];
        for (name, size, room) in objects {
            db.add(vec![
                prop("name", name),
                prop("size", size),
                prop("room", room),
            ])
            .unwrap();
        }
        let c = |p: &str, op, v: Value| Condition::new(p, op, v);
        let small_toys = Query::AnyOf(vec![vec![
            c("size", Op::Lt, Value::Float(0.1)),
            c("room", Op::Eq, "toy".into()),
        ]]);
        assert_eq!(db.ask(&small_toys), [0]);
        let car_or_cup = Query::AnyOf(vec![
            vec![c("name", Op::Eq, "car".into())],
            vec![c("name", Op::Eq, "cup".into())],
        ]);
        assert_eq!(db.ask(&car_or_cup), [1, 2]);
        assert_eq!(db.ask(&Query::All), [0, 1, 2]);
        assert_eq!(
            db.ask(&Query::AnyOf(vec![vec![c("id", Op::Ge, 1.into())]])),
            [1, 2]
        );
    }
}
