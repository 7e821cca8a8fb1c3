"""Print the pinned requirements of the running venv, one `name==version` a line.

Unlike `pip freeze` it leaves out distributions that pip did not install itself: the
ROS 2 wheels bundle the egg-info of their Python packages (rclpy, std_msgs, ...),
which are no PyPI packages and would make `pip install -r` fail. pip and setuptools
are left out too; the Makefile pins setuptools explicitly.
"""

import importlib.metadata

rows = set()
for dist in importlib.metadata.distributions():
    if dist.read_text('INSTALLER') is None:
        continue
    name = dist.metadata['Name']
    if name.lower() not in ('pip', 'setuptools'):
        rows.add(f"{name}=={dist.version}")
print('\n'.join(sorted(rows, key=str.lower)))
