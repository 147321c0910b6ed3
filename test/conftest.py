"""Shared pytest configuration: markers and a private ROS domain per test."""

import itertools
import os

import pytest

_domain_counter = itertools.count()


def pytest_configure(config):
    config.addinivalue_line('markers', 'graph: starts real ROS 2 nodes as processes')
    config.addinivalue_line('markers', 'slow: takes more than a few seconds')
    config.addinivalue_line('markers', 'colcon: builds and tests the package with colcon '
                            '(test_colcon.py)')
    config.addinivalue_line('markers', 'netns: needs root, iproute2 and nftables (network '
                            'namespaces)')


@pytest.fixture
def ros_domain_id(monkeypatch):
    """A ROS_DOMAIN_ID no other concurrently running test graph uses, set in the environment.

    Domains 1–100 are spread by process id so that two pytest runs on one machine do not meet.
    """
    domain = 1 + (os.getpid() * 13 + next(_domain_counter)) % 100
    monkeypatch.setenv('ROS_DOMAIN_ID', str(domain))
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE',
                       os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST'))
    return domain
