"""Stand-ins for habitat-sim's compiled modules (`habitat_sim`, `magnum`, `corrade`), only
as far as importing habitat-lab's dataset loader needs: habitat-sim is not on the Python
package registry. Any attribute of a stand-in module is a class that absorbs calls and
subscripts; nothing here runs when a dataset is loaded."""
import importlib.abc
import importlib.machinery
import sys
import types

COMPILED = ("habitat_sim", "magnum", "corrade")


class _Absorb(type):
    def __getattr__(cls, name):
        return _absorb(name)

    def __call__(cls, *args, **kwargs):
        return cls

    def __getitem__(cls, key):
        return cls

    def __or__(cls, other):
        return cls

    def __ror__(cls, other):
        return cls


def _absorb(name):
    return _Absorb(name, (), {})


class _Module(types.ModuleType):
    __path__ = []

    def __getattr__(self, name):
        if name.startswith("__"):
            raise AttributeError(name)
        return _absorb(name)


class _Finder(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    def find_spec(self, fullname, path, target=None):
        if fullname.split(".")[0] in COMPILED:
            return importlib.machinery.ModuleSpec(fullname, self, is_package=True)
        return None

    def create_module(self, spec):
        return _Module(spec.name)

    def exec_module(self, module):
        pass


sys.meta_path.insert(0, _Finder())
