//! `joint_states_in`: a measured joint state completed with every passive coordinate.

use super::*;

impl NodeCore {
    /// `joint_states_in`: completes a measured joint state with every passive coordinate, by a
    /// solve from the last completed configuration (so in its assembly mode) with the measured
    /// coordinates held at the input's positions. With velocities in the input, the passive
    /// velocities are `-J_p+ J_a qdot_a` (the solver's constraint Jacobian at the completed
    /// configuration). The output has every joint coordinate and the input's stamp. A joint
    /// measured in part keeps its other coordinates (velocity 0). The held design never changes
    /// here; an input that is refused or does not assemble gives an error, counted in
    /// [`NodeCore::completions`].
    pub fn complete(&mut self, input: &JointState) -> Result<JointState, String> {
        let result = self.try_complete(input);
        let c = &mut self.completions;
        match &result {
            Ok(_) => c.completed += 1,
            Err(e) => {
                c.failed += 1;
                c.last_failure = Some(e.clone());
            }
        }
        result
    }

    fn try_complete(&mut self, input: &JointState) -> Result<JointState, String> {
        let n = input.name.len();
        if input.position.len() != n {
            return Err(format!("{n} names but {} positions", input.position.len()));
        }
        if !input.velocity.is_empty() && input.velocity.len() != n {
            return Err(format!("{n} names but {} velocities", input.velocity.len()));
        }
        // (index in the input, joint, component) of each measured coordinate.
        let mut measured: Vec<(usize, usize, usize)> = Vec::new();
        if self.settings.actuated.is_empty() {
            for (i, name) in input.name.iter().enumerate() {
                let (k, c) = coordinate(&self.model, name).ok_or_else(|| format!("unknown coordinate '{name}'"))?;
                measured.push((i, k, c));
            }
        } else {
            for name in &self.settings.actuated {
                let i = input
                    .name
                    .iter()
                    .position(|x| x == name)
                    .ok_or_else(|| format!("the input has no actuated coordinate '{name}'"))?;
                let (k, c) = coordinate(&self.model, name).ok_or_else(|| format!("unknown coordinate '{name}'"))?;
                measured.push((i, k, c));
            }
        }
        for &(i, k, c) in &measured {
            if measured.iter().filter(|m| (m.1, m.2) == (k, c)).count() > 1 {
                return Err(format!("coordinate '{}' given twice", input.name[i]));
            }
            let finite = input.position[i].is_finite() && input.velocity.get(i).is_none_or(|v| v.is_finite());
            if !finite {
                return Err(format!("coordinate '{}': not a finite value", input.name[i]));
            }
        }
        let changes = crate::reassemble::hold_coordinates(
            &self.model,
            &self.tracked,
            measured.iter().map(|&(i, k, c)| (k, c, input.position[i])),
        );
        let held: Vec<crate::params::Param> = changes.iter().map(|c| c.param).collect();
        let free = crate::params::free_params(&self.model, &[], &held).map_err(|e| e.to_string())?;
        let opts = options(&self.settings);
        let o = solver::solve(&self.model, &mut self.ws, &self.tracked, &changes, &free, &opts);
        let r = &o.report;
        self.completions.last_residual = Some(r.residual_norm);
        self.completions.worst_cut = r
            .cut_residuals
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.total_cmp(b.1))
            .map(|(c, v)| (self.model.joints[self.model.cuts[c].joint].name.clone(), *v));
        if !r.converged {
            return Err(r.message.clone());
        }
        self.tracked = o.design;
        let mut out = self.joint_state_of(&self.tracked, input.header.stamp);
        if !input.velocity.is_empty() {
            out.velocity = self.velocities(&measured, &input.velocity, &free, &opts);
        }
        Ok(out)
    }

    /// Every coordinate's velocity at the tracked configuration (joint_states order): the
    /// measured ones from `qdot`, the `free` ones `-J_p+ J_a qdot_a`, the others 0.
    fn velocities(
        &mut self,
        measured: &[(usize, usize, usize)],
        qdot: &[f64],
        free: &[crate::params::Param],
        opts: &SolveOptions,
    ) -> Vec<f64> {
        use crate::params::{Field, Unknown};
        let actuated: Vec<Unknown> =
            measured.iter().map(|&(_, joint, component)| Unknown { joint, field: Field::Q, component }).collect();
        let passive = crate::params::unknowns(&self.model, free);
        crate::kinematics::residual(&self.model, &self.tracked, &mut self.ws.kinematics);
        crate::kinematics::jacobian(&self.model, &mut self.ws.kinematics, &actuated);
        let qa = nalgebra::DVector::from_iterator(measured.len(), measured.iter().map(|m| qdot[m.0]));
        let rhs = &self.ws.kinematics.jacobian * qa;
        crate::kinematics::jacobian(&self.model, &mut self.ws.kinematics, &passive);
        let qp = solver::min_norm_solve(&self.ws.kinematics.jacobian, &rhs, opts.rank_tolerance);
        let mut v = vec![0.0; self.model.nq];
        for (&(i, k, c), _) in measured.iter().zip(0..) {
            v[self.model.joints[k].q_offset + c] = qdot[i];
        }
        for (u, x) in passive.iter().zip(qp.iter()) {
            v[self.model.joints[u.joint].q_offset + u.component] = *x;
        }
        self.model
            .joints
            .iter()
            .filter(|j| !j.cut)
            .flat_map(|j| (0..j.nq()).map(move |c| j.q_offset + c))
            .map(|at| v[at])
            .collect()
    }
}
