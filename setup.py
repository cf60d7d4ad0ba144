import importlib.util
from glob import glob
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

package_name = 'sh60_rotor'


class build_py_with_map_digest(build_py):
    """build_py, then the digest of the feature map's code as installed
    (rotor_hums/maps/sources.py, loaded by path: nothing of the packages is imported), so an
    installed copy does not hash its sources in every process. Editable installs get none:
    their sources change under them, they hash them once per process instead."""

    def run(self):
        super().run()
        if getattr(self, 'editable_mode', False):
            return
        spec = importlib.util.spec_from_file_location(
            'map_sources', Path(__file__).resolve().parent / 'rotor_hums/maps/sources.py')
        sources = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(sources)
        out = Path(self.build_lib) / 'rotor_hums' / 'maps' / sources.DIGEST_FILE
        out.write_text(sources.tree_digest(Path(self.build_lib)) + '\n')


setup(
    name=package_name,
    version='0.1.0',
    # Explicit on purpose: auto-discovery trips over config/, resource/, msg/ ...
    # Every new subpackage (a directory with __init__.py) MUST be added here,
    # or it will be missing from colcon/pip installs (test_package_layout checks).
    packages=['rotor_sim', 'rotor_sim.bags', 'rotor_sim.cli', 'rotor_sim.codec',
              'rotor_sim.reports', 'rotor_sim.ros',
              'rotor_hums', 'rotor_hums.cli', 'rotor_hums.ingest', 'rotor_hums.maps',
              'rotor_hums.monitor', 'rotor_hums.ros', 'rotor_hums.rtb', 'rotor_hums.study',
              'rotor_hums.usage', 'rotor_bench', 'rotor_bench.ros'],
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config',
         glob('config/*.yaml') + glob('config/*.json') + glob('config/*.csv')
         + glob('config/*.md')),
        ('share/' + package_name + '/config/missions', glob('config/missions/*.yaml')),
        ('share/' + package_name + '/config/usage', glob('config/usage/*.yaml')),
        ('share/' + package_name + '/config/airfoils',
         glob('config/airfoils/*.yaml') + glob('config/airfoils/*.c81')),
        ('share/' + package_name + '/msg', glob('msg/*.msg')),
        ('share/' + package_name + '/launch',
         glob('launch/*.launch.py') + glob('launch/*.launch.xml')),
        # the reference dataset (rotor_evaluate's default, rotor_replay's examples)
        ('share/' + package_name + '/bags', glob('bags/*.md') + glob('bags/*.json')),
    ] + [('share/' + package_name + '/' + d, sorted(glob(d + '/*')))
         for d in sorted(glob('bags/*')) if glob(d + '/metadata.yaml')],
    install_requires=['numpy', 'scipy', 'matplotlib', 'PyYAML', 'rosbags', 'rainflow'],
    extras_require={'test': ['pytest', 'mcap', 'mcap-ros2-support'],
                    'study': ['dask', 'distributed', 'pyarrow', 'pandas', 'statsmodels']},
    cmdclass={'build_py': build_py_with_map_digest},
    zip_safe=True,
    maintainer='sh60_rotor team',
    maintainer_email='team@example.com',
    description='Emulated instrumented SH-60 main rotor (aeroelastic analysis, faults) '
                'and a HUMS node',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'rotor_demo = rotor_hums.cli.demo:main',
            'rotor_trim = rotor_sim.cli.trim:main',
            'rotor_record = rotor_sim.cli.record:main',
            'rotor_replay = rotor_sim.cli.replay:main',
            'rotor_make_dataset = rotor_sim.cli.make_dataset:main',
            'rotor_evaluate = rotor_hums.cli.evaluate:main',
            'rotor_benchmark = rotor_bench.cli:main',
            'rotor_fanplot = rotor_sim.cli.fanplot:main',
            'rotor_tables = rotor_sim.cli.tables:main',
            'rotor_sim_node = rotor_sim.ros.node_entry:rotor_sim_node',
            'hums_node = rotor_hums.ros.node_entry:hums_node',
            'hums_feature_map = rotor_hums.cli.feature_map:main',
            'rotor_study = rotor_hums.cli.study:main',
            'rtb_node = rotor_hums.ros.node_entry:rtb_node',
            'rotor_rtb = rotor_hums.cli.rtb:main',
            'rotor_usage = rotor_hums.cli.usage:main',
        ],
    },
)
