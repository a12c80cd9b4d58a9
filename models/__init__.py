"""Model files of the sort station, addressed as ``package://scrapsort_models/...``."""

import pathlib

from pydrake.multibody.parsing import Parser

PACKAGE_NAME = "scrapsort_models"
MODELS_DIRECTORY = pathlib.Path(__file__).resolve().parent


def AddScrapsortPackage(parser: Parser) -> None:
    """Registers ``package://scrapsort_models`` with the parser's package map."""
    package_map = parser.package_map()
    if not package_map.Contains(PACKAGE_NAME):
        package_map.AddPackageXml(str(MODELS_DIRECTORY / "package.xml"))


def PackageUrl(relative_path: str) -> str:
    """Returns the package URL of a model file given relative to ``models/``."""
    return f"package://{PACKAGE_NAME}/{relative_path}"
