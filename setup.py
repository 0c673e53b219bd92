"""Build script: the Cython kernels (block clustering, the plume's likelihood), the apps/ shells
as auvplume.apps.*, and the missions/ folder as auvplume.missions (so `auvplume demo` finds them
after `pip install .`).

Metadata lives in pyproject.toml; this file only says what setuptools cannot read from it.
"""
import numpy
from Cython.Build import cythonize
from setuptools import Extension, find_packages, setup

APPS = ["iPing360Device", "pPlumeDetector", "pSurveyPlanner", "pProbMapper", "pNavXY",
        "uSimAUV", "uSimUviLux", "uSimPing360", "uProcessWatch", "pNodeReporter",
        "pHelmIvP"]

extensions = [
    Extension(
        name,
        [f"src/{name.replace('.', '/')}.pyx"],
        include_dirs=[numpy.get_include()],
        define_macros=[("NPY_NO_DEPRECATED_API", "NPY_1_7_API_VERSION")],
        extra_compile_args=["-O3"],
    )
    for name in ("auvplume.detection._block_cluster", "auvplume.probmap._likelihood")
]

package_dir = {"": "src", "auvplume.apps": "apps", "auvplume.missions": "missions"}
package_dir.update({f"auvplume.apps.{name}": f"apps/{name}" for name in APPS})

setup(
    package_dir=package_dir,
    packages=find_packages("src") + ["auvplume.apps", "auvplume.missions"]
    + [f"auvplume.apps.{name}" for name in APPS],
    package_data={
        "auvplume.apps.iPing360Device": ["Ping360.ini"],
        "auvplume.view": ["static/*.html", "static/*.js", "static/*.css"],
        "auvplume.apps": ["*/README.md", "*/*.moos"],
        "auvplume.missions": ["*/*.moos", "*/*.bhv", "*/*.ini", "*/*.json", "*/*.sh", "*/README.md", "README.md"],
    },
    include_package_data=True,
    ext_modules=cythonize(extensions, language_level=3),
    zip_safe=False,
)
