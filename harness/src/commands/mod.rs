pub mod inspect;
pub mod pomdp;
pub mod verify;
