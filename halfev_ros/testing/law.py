# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
""":func:`controller_node`: a Python law (:mod:`halfev_ros.laws`) as a graph node."""

from halfev_ros.laws import LAW_ROLES, check_law_class


class _LawNodeFactory:
    """``make(namespace, params=...) -> Node`` of one law class; :func:`run_graph` passes the
    role's parameters (the ones ``halfev-sim --controller`` resets the law with)."""

    takes_role_params = True

    def __init__(self, cls, role, params):
        self.cls, self.role, self.params = cls, role, params

    def __call__(self, namespace, params=None):
        from halfev_ros.nodes.law_node import LawNode
        given = self.params if self.params is not None else params
        if given is None:
            from halfev_ros.config.params import ConfigError
            raise ConfigError(f"controller_node({self.cls.__name__}): no parameters for "
                              f"reset(); pass params= or give it to run_graph")
        return LawNode(self.cls, given, self.role, namespace=namespace)


def controller_node(cls, role="speed_pi", params=None):
    """A node maker for ``run_graph(..., nodes={role: controller_node(cls, role)})``: the law
    class ``cls`` (``reset(params)``, ``step(inputs) -> output``) in ``role`` (any of
    ``contract.ROLES``: driver, speed_pi, traction, current_pi, commutation). The node
    subscribes the role's inputs with their contract types, pairs the n-th message of each
    into tick n and publishes one answer per tick; a law that raises or answers garbage fails
    the node with one line and the run stops. ``params`` (default: the run's, as
    ``halfev-sim --controller`` gives them) are the law's ``reset`` values."""
    if role not in LAW_ROLES:
        from halfev_ros.config.params import ConfigError
        raise ConfigError(f"controller_node: role {role!r} cannot take a Python law; roles: "
                          f"{', '.join(LAW_ROLES)}")
    return _LawNodeFactory(check_law_class(cls), role, params)
