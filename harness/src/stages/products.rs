//! What the stages of one run hand to each other: typed values, each made by one stage.
//!
//! A stage declares what it makes ([`super::StageKind::produces`]) and what it reads
//! ([`super::StageKind::requires`]); [`super::dependency_problems`] checks, before anything runs,
//! that every value read is made by an earlier stage of the pipeline. At run time a stage puts
//! its values into [`Products`] and later stages get them by type: no stage reads a field that
//! another may or may not have set.

use std::any::{Any, TypeId};
use std::collections::HashMap;

use anyhow::{anyhow, Result};

/// A value that one stage makes for the later ones.
pub trait Product: Any {
    /// What makes it, as the dependency check and a stage's error say: "the srs stage".
    const MADE_BY: &'static str;
}

/// A product's identity: its type and who makes it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ProductId {
    type_id: TypeId,
    pub made_by: &'static str,
}

impl ProductId {
    pub fn of<P: Product>() -> ProductId {
        ProductId {
            type_id: TypeId::of::<P>(),
            made_by: P::MADE_BY,
        }
    }
}

/// The values made so far in a run, one per product type.
#[derive(Default)]
pub struct Products {
    values: HashMap<TypeId, Box<dyn Any>>,
}

impl Products {
    /// Stores a stage's product (replacing an earlier one of the same type).
    pub fn put<P: Product>(&mut self, value: P) {
        self.values.insert(TypeId::of::<P>(), Box::new(value));
    }

    /// The product, if its stage ran.
    pub fn find<P: Product>(&self) -> Option<&P> {
        self.values.get(&TypeId::of::<P>())?.downcast_ref()
    }

    /// The product, or an error naming the stage that makes it.
    pub fn get<P: Product>(&self) -> Result<&P> {
        self.find()
            .ok_or_else(|| anyhow!("needs {}, which did not run", P::MADE_BY))
    }

    /// Removes and returns the product.
    pub fn take<P: Product>(&mut self) -> Option<P> {
        let value = self.values.remove(&TypeId::of::<P>())?;
        value.downcast().ok().map(|b| *b)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Counted(usize);
    impl Product for Counted {
        const MADE_BY: &'static str = "the counting stage";
    }

    #[test]
    fn products_are_found_by_type_and_a_missing_one_names_its_stage() {
        let mut p = Products::default();
        let err = p
            .get::<Counted>()
            .err()
            .expect("nothing put yet")
            .to_string();
        assert_eq!(err, "needs the counting stage, which did not run");
        p.put(Counted(3));
        assert_eq!(p.get::<Counted>().unwrap().0, 3);
        assert_eq!(p.take::<Counted>().map(|c| c.0), Some(3));
        assert!(p.find::<Counted>().is_none());
        assert_eq!(ProductId::of::<Counted>().made_by, "the counting stage");
    }
}
