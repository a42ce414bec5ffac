"""A Dask cluster secured with TLS on 127.0.0.1 (docs/cluster.md): a throwaway CA and one
certificate for every role, a TLS scheduler and worker started as the docs start them, a smoke
sweep through them with --tls-*, and a plain tcp:// client (or one without certificates)
refused by the scheduler."""

import datetime
import ipaddress
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow

cryptography = pytest.importorskip("cryptography")


def _write_certificates(folder: Path) -> dict[str, Path]:
    """A self-signed CA and a certificate for 127.0.0.1 / localhost signed by it (PEM files)."""
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

    now = datetime.datetime.now(datetime.UTC)
    valid = {"not_valid_before": now - datetime.timedelta(minutes=5),
             "not_valid_after": now + datetime.timedelta(days=1)}

    def name(common: str) -> x509.Name:
        return x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, common)])

    ca_key = ec.generate_private_key(ec.SECP256R1())
    ca = (x509.CertificateBuilder().subject_name(name("uavdc test CA")).issuer_name(name("uavdc test CA"))
          .public_key(ca_key.public_key()).serial_number(x509.random_serial_number())
          .not_valid_before(valid["not_valid_before"]).not_valid_after(valid["not_valid_after"])
          .add_extension(x509.BasicConstraints(ca=True, path_length=None), critical=True)
          .sign(ca_key, hashes.SHA256()))
    key = ec.generate_private_key(ec.SECP256R1())
    cert = (x509.CertificateBuilder().subject_name(name("uavdc-cluster")).issuer_name(ca.subject)
            .public_key(key.public_key()).serial_number(x509.random_serial_number())
            .not_valid_before(valid["not_valid_before"]).not_valid_after(valid["not_valid_after"])
            .add_extension(x509.SubjectAlternativeName([x509.DNSName("localhost"),
                                                         x509.IPAddress(ipaddress.ip_address("127.0.0.1"))]),
                           critical=False)
            .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH,
                                                  ExtendedKeyUsageOID.CLIENT_AUTH]), critical=False)
            .sign(ca_key, hashes.SHA256()))
    paths = {"ca": folder / "ca.pem", "cert": folder / "cert.pem", "key": folder / "key.pem"}
    paths["ca"].write_bytes(ca.public_bytes(serialization.Encoding.PEM))
    paths["cert"].write_bytes(cert.public_bytes(serialization.Encoding.PEM))
    paths["key"].write_bytes(key.private_bytes(serialization.Encoding.PEM,
                                               serialization.PrivateFormat.PKCS8,
                                               serialization.NoEncryption()))
    return paths


@pytest.fixture
def tls_cluster(tmp_path):
    """A TLS scheduler and one single-threaded worker on 127.0.0.1; yields (address, certs)."""
    certs = _write_certificates(tmp_path)
    tls = ["--tls-ca-file", str(certs["ca"]), "--tls-cert", str(certs["cert"]),
           "--tls-key", str(certs["key"])]
    scheduler_file = tmp_path / "scheduler.json"
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    procs = [subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler",
                               "--protocol", "tls", "--host", "127.0.0.1", "--port", "0",
                               "--no-dashboard", "--scheduler-file", str(scheduler_file), *tls],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)]
    try:
        deadline = time.monotonic() + 60
        while not scheduler_file.exists() and time.monotonic() < deadline:
            time.sleep(0.2)
        assert scheduler_file.exists(), "the TLS scheduler did not start"
        time.sleep(0.2)  # the file is written whole, but give the writer a moment
        address = json.loads(scheduler_file.read_text())["address"]
        assert address.startswith("tls://127.0.0.1:")
        procs.append(subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", address,
                                       "--nworkers", "1", "--nthreads", "1", "--no-dashboard", *tls],
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env))
        from distributed import Client
        from distributed.security import Security

        security = Security(tls_ca_file=str(certs["ca"]), tls_client_cert=str(certs["cert"]),
                            tls_client_key=str(certs["key"]), require_encryption=True)
        with Client(address, security=security, timeout=30) as client:
            client.wait_for_workers(1, timeout=60)
            assert all(w.startswith("tls://") for w in client.scheduler_info()["workers"])
        yield address, certs
    finally:
        for proc in reversed(procs):
            proc.terminate()
        for proc in reversed(procs):
            try:
                proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                proc.kill()


def _sweep(*args, cwd):
    return subprocess.run([sys.executable, "-m", "sweeps.run", *args], capture_output=True, text=True,
                          cwd=cwd, timeout=300)


def test_smoke_sweep_runs_through_a_tls_cluster(tls_cluster, tmp_path):
    address, certs = tls_cluster
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    res = _sweep("fig_antenna", "--preset", "smoke", "--seeds", "1", "--algorithms", "random,greedy",
                 "--backend", "dask", "--scheduler", address, "--tls-ca-file", str(certs["ca"]),
                 "--tls-cert", str(certs["cert"]), "--tls-key", str(certs["key"]),
                 "--tracking-uri", uri, "--results-dir", str(tmp_path / "results"), "--no-progress",
                 cwd=Path(__file__).resolve().parents[1])
    assert res.returncode == 0, res.stdout + res.stderr
    assert "4 finished, 0 failed" in res.stdout, res.stdout
    assert (tmp_path / "results" / "fig_antenna.csv").is_file()


def test_plain_clients_are_refused_by_the_tls_scheduler(tls_cluster, tmp_path):
    address, certs = tls_cluster
    root = Path(__file__).resolve().parents[1]
    plain = address.replace("tls://", "tcp://")
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    common = ["fig_antenna", "--preset", "smoke", "--seeds", "1", "--algorithms", "random",
              "--backend", "dask", "--tracking-uri", uri, "--connect-timeout", "3", "--no-progress"]
    # tcp:// to the TLS port: the handshake never completes
    res = _sweep(*common, "--scheduler", plain, cwd=root)
    assert res.returncode == 2 and "unreachable" in res.stderr and plain in res.stderr, res.stderr
    # tls:// without a client certificate: the scheduler demands one
    res = _sweep(*common, "--scheduler", address, cwd=root)
    assert res.returncode == 2 and address in res.stderr, res.stderr
    # and the Dask client itself, over plain TCP
    from distributed import Client

    with pytest.raises((OSError, TimeoutError)):
        Client(plain, timeout=3)
