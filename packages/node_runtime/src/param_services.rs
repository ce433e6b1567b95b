//! The six standard parameter services (`ros2 param list/get/set/describe/dump`), answering
//! both rmw request mappings, plus `/parameter_events` on every committed change.

use interfaces::rcl_interfaces::msg::{
    ListParametersResult, Parameter, ParameterDescriptor, ParameterEvent, SetParametersResult,
};
use interfaces::rcl_interfaces::srv::{
    DescribeParameters, DescribeParameters_Response, GetParameterTypes, GetParameterTypes_Response,
    GetParameters, GetParameters_Response, ListParameters, ListParameters_Request,
    ListParameters_Response, SetParameters, SetParameters_Response, SetParametersAtomically,
    SetParametersAtomically_Response,
};
use ros2_client::Publisher;

use crate::RuntimeError;
use crate::clock::Clock;
use crate::params::{NodeParams, Parameters, from_parameter_value, to_parameter_value};
use crate::service::{DualServer, ServiceServer};

pub struct ParamServices<P: NodeParams> {
    params: Parameters<P>,
    node_fqn: String,
    clock: Clock,
    events: Publisher<ParameterEvent>,
    get: ServiceServer<GetParameters>,
    set: ServiceServer<SetParameters>,
    set_atomically: ServiceServer<SetParametersAtomically>,
    list: ServiceServer<ListParameters>,
    describe: ServiceServer<DescribeParameters>,
    types: ServiceServer<GetParameterTypes>,
}

impl<P: NodeParams> ParamServices<P> {
    pub fn new(
        node: &mut ros2_client::Node,
        node_fqn: &str,
        params: Parameters<P>,
        clock: Clock,
        events: Publisher<ParameterEvent>,
    ) -> Result<Self, RuntimeError> {
        let name = |s: &str| format!("{node_fqn}/{s}");
        Ok(ParamServices {
            get: DualServer::new::<GetParameters>(node, &name("get_parameters"))?,
            set: DualServer::new::<SetParameters>(node, &name("set_parameters"))?,
            set_atomically: DualServer::new::<SetParametersAtomically>(
                node,
                &name("set_parameters_atomically"),
            )?,
            list: DualServer::new::<ListParameters>(node, &name("list_parameters"))?,
            describe: DualServer::new::<DescribeParameters>(node, &name("describe_parameters"))?,
            types: DualServer::new::<GetParameterTypes>(node, &name("get_parameter_types"))?,
            params,
            node_fqn: node_fqn.to_owned(),
            clock,
            events,
        })
    }

    /// Answer every waiting request; returns how many were served.
    pub fn poll(&mut self) -> usize {
        self.poll_with(&mut |_| Ok(()))
    }

    /// As [`Self::poll`], with every set (after `P::validate`) first offered to `accept`,
    /// which may refuse it with a reason: a component takes the new values before the
    /// reply says they were set.
    pub fn poll_with(&mut self, accept: &mut dyn FnMut(&P) -> Result<(), String>) -> usize {
        let mut served = 0;
        while let Some((id, request)) = self.get.try_recv() {
            let values = request
                .names
                .iter()
                .map(|n| {
                    self.params
                        .entry(n)
                        .map(|e| to_parameter_value(&e.value))
                        .unwrap_or_default()
                })
                .collect();
            let _ = self.get.reply(&id, &GetParameters_Response { values });
            served += 1;
        }
        while let Some((id, request)) = self.set.try_recv() {
            let results = request
                .parameters
                .iter()
                .map(|p| self.set_parameters(std::slice::from_ref(p), accept))
                .collect();
            let _ = self.set.reply(&id, &SetParameters_Response { results });
            served += 1;
        }
        while let Some((id, request)) = self.set_atomically.try_recv() {
            let result = self.set_parameters(&request.parameters, accept);
            let _ = self
                .set_atomically
                .reply(&id, &SetParametersAtomically_Response { result });
            served += 1;
        }
        while let Some((id, request)) = self.list.try_recv() {
            let _ = self.list.reply(&id, &self.list_parameters(&request));
            served += 1;
        }
        while let Some((id, request)) = self.describe.try_recv() {
            let descriptors = request
                .names
                .iter()
                .map(|n| match self.params.entry(n) {
                    Some(e) => ParameterDescriptor {
                        name: e.name,
                        r#type: e.type_code,
                        description: e.description,
                        read_only: e.read_only,
                        ..Default::default()
                    },
                    None => ParameterDescriptor {
                        name: n.clone(),
                        ..Default::default()
                    },
                })
                .collect();
            let _ = self
                .describe
                .reply(&id, &DescribeParameters_Response { descriptors });
            served += 1;
        }
        while let Some((id, request)) = self.types.try_recv() {
            let types = request
                .names
                .iter()
                .map(|n| self.params.entry(n).map_or(0, |e| e.type_code))
                .collect();
            let _ = self.types.reply(&id, &GetParameterTypes_Response { types });
            served += 1;
        }
        served
    }

    fn set_parameters(
        &self,
        parameters: &[Parameter],
        accept: &mut dyn FnMut(&P) -> Result<(), String>,
    ) -> SetParametersResult {
        let mut values = Vec::new();
        for p in parameters {
            match from_parameter_value(&p.value) {
                Some(v) => values.push((p.name.clone(), v)),
                None => {
                    return SetParametersResult {
                        successful: false,
                        reason: format!("parameter '{}' cannot be undeclared", p.name),
                    };
                }
            }
        }
        match self.params.set_all_accepted(&values, accept) {
            Ok(()) => {
                tracing::info!(
                    "parameters set: {}",
                    values
                        .iter()
                        .map(|(n, v)| format!("{n}={v}"))
                        .collect::<Vec<_>>()
                        .join(", ")
                );
                let event = ParameterEvent {
                    stamp: self.clock.now(),
                    node: self.node_fqn.clone(),
                    changed_parameters: parameters.to_vec(),
                    ..Default::default()
                };
                let _ = self.events.publish(event);
                SetParametersResult {
                    successful: true,
                    reason: String::new(),
                }
            }
            Err(reason) => {
                tracing::warn!("parameter set rejected: {reason}");
                SetParametersResult {
                    successful: false,
                    reason,
                }
            }
        }
    }

    fn list_parameters(&self, request: &ListParameters_Request) -> ListParameters_Response {
        let depth = request.depth as usize;
        let mut result = ListParametersResult::default();
        for name in self.params.names() {
            let under_prefix = request.prefixes.is_empty()
                || request
                    .prefixes
                    .iter()
                    .any(|p| name == *p || name.starts_with(&format!("{p}.")));
            let levels = name.matches('.').count() + 1;
            let within_depth =
                depth == ListParameters_Request::DEPTH_RECURSIVE as usize || levels <= depth;
            if !(under_prefix && within_depth) {
                continue;
            }
            if let Some((prefix, _)) = name.rsplit_once('.')
                && !result.prefixes.iter().any(|p| p == prefix)
            {
                result.prefixes.push(prefix.to_owned());
            }
            result.names.push(name);
        }
        ListParameters_Response { result }
    }
}
