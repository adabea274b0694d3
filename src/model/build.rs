//! From a batch and settings to a complete [`Model`].

use super::{Model, TrainingInfo};
use crate::dataset::Batch;
use crate::fitted_q::{Observer, train};
use crate::params::TrainParams;

impl Model {
    /// Checks `params`, trains on `batch` and assembles the model with its
    /// training record. The action count is `params.actions` or the batch's.
    pub fn train(batch: &Batch, params: TrainParams, observer: &mut dyn Observer) -> crate::Result<Model> {
        let valid = params.clone().check()?;
        let n_actions = params.actions.unwrap_or(batch.n_actions);
        let names = match &params.action_names {
            Some(names) if names.len() != n_actions => {
                return Err(crate::params::ParamsError::new(
                    "action_names",
                    "one name per action",
                    format!("{} names for {n_actions} actions", names.len()),
                )
                .into());
            }
            Some(names) => names.clone(),
            None => (0..n_actions).map(|a| format!("a{a}")).collect(),
        };
        let trained = train(batch, names.clone(), &valid, observer)?;
        let mut params = params;
        params.actions = Some(n_actions);
        params.action_names = Some(names);
        Ok(Model {
            info: TrainingInfo {
                bftq_version: env!("CARGO_PKG_VERSION").to_string(),
                params,
                data_fingerprint: format!("{:016x}", batch.fingerprint()),
                data_summary: batch.summary(),
                report: trained.report,
            },
            policy: trained.policy,
        })
    }
}
