//! b's clock against a's: the model (offset, rate, jump, one covariance with the extrinsic),
//! where its rounds start, and the rule of each round.
//!
//! The decision of which terms the data show is the pair calibration's
//! (`calibrate::clock`): it fits the model through the rounds of the offset estimate, and
//! writes the warnings a model earns.

mod model;
mod rounds;
mod start;

pub use model::{
    ClockCovariance, ClockJump, ClockModel, ClockRate, Finding, Term, TimeStatus, Unresolved,
    WindowScatter,
};
pub use rounds::{after_round, step_limit, Round};
pub use start::{starting_offset, Anchor, Named, AMBIGUOUS_MARGIN};
