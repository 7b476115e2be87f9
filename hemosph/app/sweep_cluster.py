"""The sweep's own Dask cluster: loopback only, mutual TLS, and no HTTP server unless asked.

Contract
--------
* :func:`local_cluster` starts a ``SpecCluster`` laid out as ``LocalCluster(processes=True,
  threads_per_worker=1)`` would be (a scheduler in this process, one Nanny per worker, each worker in
  its own process), with three differences that close what a plain LocalCluster leaves open on a
  shared machine (issue 26):

  - every comm (scheduler, nannies, workers) listens on ``tls://127.0.0.1`` with a fresh in-memory
    key pair from ``distributed.security.Security.temporary()`` and ``require_encryption``: a peer
    must present a certificate signed by that one-off CA, which only this process and the workers it
    spawned hold.  A plain ``tcp://`` client, or a ``tls://`` client without the certificate, is
    refused at the handshake, so another user of the machine can no longer ``Client(...).run(...)``
    code in the workers;
  - no HTTP server listens at all, neither the scheduler's (a LocalCluster with
    ``dashboard_address=None`` still serves its info, JSON, Prometheus and proxy routes on
    127.0.0.1:8787: distributed always calls ``start_http_server``) nor each worker's.  With
    ``dashboard=True`` the scheduler's is served as distributed would, on ``127.0.0.1:8787``
    (the next free port if taken), plain HTTP;
  - the Security object is returned with the cluster, and ``Client(cluster)`` picks it up.

  It needs ``cryptography`` (the ``sweep``, ``big`` and ``dev`` extras carry it).
* The two classes below change only ``start_http_server``: it keeps the routing application (code that
  adds handlers to it still works) and opens no socket.  They are importable by name, as the Nanny's
  worker process needs.
"""

from __future__ import annotations

import logging

import cryptography  # noqa: F401  - Security.temporary() needs it; missing, the CLI names the extra (cli.EXTRAS)
from distributed import Nanny, Scheduler, SpecCluster, Worker
from distributed.http.routing import RoutingApplication
from distributed.security import Security

HOST = "127.0.0.1"
DASHBOARD_ADDRESS = f"{HOST}:8787"


class _NoHttp:
    """Mixin: ``start_http_server`` builds the routes and serves nothing (unless ``http=True``)."""

    _serve_http = False

    def start_http_server(self, routes, dashboard_address, default_port=0, ssl_options=None):
        if self._serve_http:
            return super().start_http_server(routes, dashboard_address, default_port, ssl_options)
        self.http_application = RoutingApplication(routes)  # never listened on


class LoopbackScheduler(_NoHttp, Scheduler):
    """A Scheduler without an HTTP server unless ``http=True``."""

    def __init__(self, *args, http: bool = False, **kwargs):
        self._serve_http = bool(http)
        super().__init__(*args, **kwargs)


class NoHttpWorker(_NoHttp, Worker):
    """A Worker without an HTTP server."""


def local_cluster(n_workers: int, *, dashboard: bool = False, silence_logs=logging.ERROR) -> SpecCluster:
    """Start the sweep's cluster (see the module docstring); ``cluster.security`` holds its credentials."""
    from distributed.worker_memory import parse_memory_limit

    security = Security.temporary()  # require_encryption=True; key and certificate in memory only
    common = {"host": HOST, "protocol": "tls://", "security": security}
    scheduler = {"cls": LoopbackScheduler,
                 "options": {**common, "port": 0, "http": dashboard, "dashboard": dashboard,
                             "dashboard_address": DASHBOARD_ADDRESS if dashboard else None}}
    worker = {"cls": Nanny,
              "options": {**common, "nthreads": 1, "worker_class": NoHttpWorker, "dashboard": False,
                          "dashboard_address": None, "silence_logs": silence_logs,
                          "memory_limit": parse_memory_limit("auto", 1, n_workers,
                                                             logger=logging.getLogger(__name__))}}
    return SpecCluster(scheduler=scheduler, workers={i: worker for i in range(n_workers)}, worker=worker,
                       security=security, silence_logs=silence_logs)


__all__ = ["local_cluster", "LoopbackScheduler", "NoHttpWorker", "HOST", "DASHBOARD_ADDRESS"]
