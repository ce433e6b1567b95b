//! `ros2 param set` from Rust: sets parameters of another node through its
//! `set_parameters` service (tests, tools, a supervisor).

use std::time::{Duration, Instant};

use interfaces::rcl_interfaces::msg::{Parameter, SetParametersResult};
use interfaces::rcl_interfaces::srv::{SetParameters_Request, SetParameters_Response};
use ros2_client::{Name, ServiceMapping, ServiceTypeName};
use serde_json::Value;

use crate::params::{NodeParams, to_parameter_value};
use crate::{Node, QosClass, RuntimeError};

/// Sets `values` on the node `target` (fully qualified, `/servo`), one result per value, as
/// `ros2 param set` does. Requests are re-sent until discovery has matched the service or
/// `timeout` passed; `serve` runs between tries (a caller that must keep its own loop going).
pub fn set_remote<P: NodeParams>(
    node: &mut Node<P>,
    target: &str,
    values: &[(&str, Value)],
    timeout: Duration,
    serve: &mut dyn FnMut(),
) -> Result<Vec<SetParametersResult>, RuntimeError> {
    let service = format!("{target}/set_parameters");
    let name =
        Name::parse(&service).map_err(|e| RuntimeError::Name(format!("{service}: {e:?}")))?;
    let client = node
        .ros_node()
        .create_client::<SetParameters_Request, SetParameters_Response>(
            ServiceMapping::Enhanced,
            &name,
            &ServiceTypeName::new("rcl_interfaces", "SetParameters"),
            QosClass::Services.profile(),
            QosClass::Services.profile(),
        )
        .map_err(|e| crate::dds_call(format!("client {service}"), e))?;
    let request = SetParameters_Request {
        parameters: values
            .iter()
            .map(|(n, v)| Parameter {
                name: (*n).to_owned(),
                value: to_parameter_value(v),
            })
            .collect(),
    };
    let deadline = Instant::now() + timeout;
    let mut sent = Vec::new();
    let mut last: Option<Instant> = None;
    while Instant::now() < deadline {
        if last.is_none_or(|t| t.elapsed() > Duration::from_millis(500)) {
            let id = client
                .send_request(request.clone())
                .map_err(|e| crate::dds_call(service.clone(), e))?;
            sent.push(id);
            last = Some(Instant::now());
        }
        serve();
        if let Ok(Some((id, response))) = client.receive_response()
            && sent.contains(&id)
        {
            return Ok(response.results);
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    Err(RuntimeError::Dds(format!(
        "no answer from {service} within {timeout:?}"
    )))
}
