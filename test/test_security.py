"""DDS Security (SROS2) with the PyPI Jazzy wheels: measured absent, asserted so.

These tests pin the measured fact that the Fast DDS 2.14.5 of the wheels is built without
DDS Security (``-DSECURITY=OFF``). Each one FAILS as soon as a wheel gains security, so the
team notices and can then add ``scripts/security_keystore.sh`` and an enforcement test
(an unauthenticated node must not be able to publish a command into a secured graph).
See docs/networking.md, section "Security".
"""

from __future__ import annotations

import os
from pathlib import Path
import subprocess
import sys
import textwrap

import pytest

NO_SECURITY_ERROR = "This Fast DDS version doesn't have the security libraries"
SECURITY_MARKERS = (b'dds.sec.auth.plugin', b'builtin.PKI-DH', b'builtin.Access-Permissions',
                    b'builtin.AES-GCM-GMAC', b'dds.sec.crypto.plugin')
GAINED = ('the wheels seem to have gained DDS Security: write scripts/security_keystore.sh, '
          'an enforcement test and update docs/networking.md')


def _fastdds_library() -> Path:
    """The libfastrtps shared library the venv's rmw_fastrtps_cpp loads."""
    candidates = sorted(Path(sys.prefix, 'lib').glob('libfastrtps.so.*'))
    candidates = [p for p in candidates if not p.is_symlink()] or candidates
    if not candidates:
        pytest.fail(f'no libfastrtps.so.* under {sys.prefix}/lib: has the RMW changed?')
    return candidates[-1]


def _env(domain: int, **extra: str) -> dict[str, str]:
    env = dict(os.environ)
    for key in [k for k in env if k.startswith('ROS_SECURITY_')]:
        del env[key]
    env.update(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               FASTDDS_BUILTIN_TRANSPORTS='UDPv4', RMW_IMPLEMENTATION='rmw_fastrtps_cpp',
               PYTHONUNBUFFERED='1')
    env.pop('FASTRTPS_DEFAULT_PROFILES_FILE', None)
    env.update(extra)
    return env


CREATE_NODE = textwrap.dedent("""
    import rclpy
    rclpy.init()
    try:
        node = rclpy.create_node('uwoc_security_probe')
    except Exception as exc:
        print('CREATE_FAILED', repr(exc), flush=True)
        raise SystemExit(3)
    print('CREATE_OK', flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
""")


def _keystore(tmp_path: Path) -> Path:
    """A keystore skeleton with the enclave ``/uwoc/controller`` (rcl needs the folder)."""
    root = tmp_path / 'keystore'
    (root / 'enclaves' / 'uwoc' / 'controller').mkdir(parents=True)
    return root


def test_fastdds_library_has_no_security_plugins():
    """The library lacks every property and plugin name a security-enabled build carries."""
    data = _fastdds_library().read_bytes()
    found = [m.decode() for m in SECURITY_MARKERS if m in data]
    assert not found, f'{GAINED} (found {found} in {_fastdds_library().name})'


@pytest.mark.graph
@pytest.mark.parametrize('strategy', ['Enforce', 'Permissive'])
def test_security_enabled_node_creation_fails(tmp_path, strategy):
    """ROS_SECURITY_ENABLE=true with an existing enclave: rmw refuses to create the node.

    rcl finds the enclave folder and hands it to rmw_fastrtps, which answers with the
    compile-time message (both strategies: the enclave exists, so Permissive does not fall
    back to an unsecured participant either).
    """
    env = _env(87, ROS_SECURITY_KEYSTORE=str(_keystore(tmp_path)), ROS_SECURITY_ENABLE='true',
               ROS_SECURITY_STRATEGY=strategy, ROS_SECURITY_ENCLAVE_OVERRIDE='/uwoc/controller')
    proc = subprocess.run([sys.executable, '-c', CREATE_NODE], env=env, capture_output=True,
                          text=True, timeout=60, cwd=tmp_path)
    output = proc.stdout + proc.stderr
    assert 'CREATE_OK' not in output, f'{GAINED}\n{output}'
    assert proc.returncode == 3, output
    assert NO_SECURITY_ERROR in output, output
    assert 'Found security directory' in output, output


@pytest.mark.graph
def test_security_disabled_node_creation_works(tmp_path):
    """Control: the same keystore with ROS_SECURITY_ENABLE unset creates the node."""
    env = _env(88, ROS_SECURITY_KEYSTORE=str(_keystore(tmp_path)),
               ROS_SECURITY_ENCLAVE_OVERRIDE='/uwoc/controller')
    proc = subprocess.run([sys.executable, '-c', CREATE_NODE], env=env, capture_output=True,
                          text=True, timeout=60, cwd=tmp_path)
    assert proc.returncode == 0 and 'CREATE_OK' in proc.stdout, proc.stdout + proc.stderr


SECURE_XML = """<?xml version="1.0" encoding="UTF-8"?>
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <participant profile_name="uwoc_secure" is_default_profile="true">
      <rtps>
        <propertiesPolicy>
          <properties>
            <property><name>dds.sec.auth.plugin</name><value>builtin.PKI-DH</value></property>
            <property><name>dds.sec.auth.builtin.PKI-DH.identity_ca</name>
              <value>file://{d}/missing_ca.pem</value></property>
            <property><name>dds.sec.auth.builtin.PKI-DH.identity_certificate</name>
              <value>file://{d}/missing_cert.pem</value></property>
            <property><name>dds.sec.auth.builtin.PKI-DH.private_key</name>
              <value>file://{d}/missing_key.pem</value></property>
            <property><name>dds.sec.access.plugin</name>
              <value>builtin.Access-Permissions</value></property>
            <property><name>dds.sec.crypto.plugin</name>
              <value>builtin.AES-GCM-GMAC</value></property>
          </properties>
        </propertiesPolicy>
      </rtps>
    </participant>
  </profiles>
</dds>
"""

SUBSCRIBER = textwrap.dedent("""
    import time
    import rclpy
    from std_msgs.msg import String
    rclpy.init()
    node = rclpy.create_node('uwoc_secured_controller')
    got = []
    node.create_subscription(String, 'command', lambda m: got.append(m.data), 10)
    print('SUB_READY', flush=True)
    end = time.monotonic() + 8.0
    while time.monotonic() < end and not got:
        rclpy.spin_once(node, timeout_sec=0.1)
    print('RECEIVED', len(got), flush=True)
    rclpy.try_shutdown()
""")

INTRUDER = textwrap.dedent("""
    import time
    import rclpy
    from std_msgs.msg import String
    rclpy.init()
    node = rclpy.create_node('uwoc_intruder')
    pub = node.create_publisher(String, 'command', 10)
    end = time.monotonic() + 8.0
    while time.monotonic() < end:
        pub.publish(String(data='u=1.5'))
        rclpy.spin_once(node, timeout_sec=0.1)
    rclpy.try_shutdown()
""")


@pytest.mark.graph
def test_xml_security_properties_are_ignored(tmp_path):
    """``dds.sec.*`` in the XML are silently ignored: an unauthenticated node gets through.

    A security-enabled Fast DDS would refuse to create this participant (its certificate
    files do not exist); this one creates it unsecured, and a plain node's command reaches it.
    """
    xml = tmp_path / 'secure.xml'
    xml.write_text(SECURE_XML.format(d=tmp_path))
    sub = subprocess.Popen([sys.executable, '-c', SUBSCRIBER], stdout=subprocess.PIPE,
                           stderr=subprocess.STDOUT, text=True, cwd=tmp_path,
                           env=_env(89, FASTRTPS_DEFAULT_PROFILES_FILE=str(xml)))
    intruder = subprocess.Popen([sys.executable, '-c', INTRUDER], stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL, cwd=tmp_path, env=_env(89))
    try:
        out, _ = sub.communicate(timeout=40)
    finally:
        for proc in (sub, intruder):
            if proc.poll() is None:
                proc.kill()
            proc.wait(timeout=10)
    assert 'SUB_READY' in out, f'{GAINED}: the secured participant was refused\n{out}'
    received = int(out.split('RECEIVED', 1)[1].split()[0])
    assert received > 0, f'{GAINED}: the unauthenticated command was blocked\n{out}'
