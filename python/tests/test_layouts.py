"""Every ctypes structure of `navone.messages` against the Rust definitions (as the Rust
tests write them into `layouts.json`): size, alignment, iceoryx2 type name, and each
field's name, offset and size in order."""

import ctypes
import unittest

from navone import messages


class LayoutsMatchRust(unittest.TestCase):
    def test_every_rust_message_has_a_structure_with_its_layout(self):
        layouts = messages._DESCRIPTION["layouts"]
        self.assertEqual({l["name"] for l in layouts}, set(messages.ALL))
        for l in layouts:
            cls = messages.ALL[l["name"]]
            with self.subTest(message=l["name"]):
                self.assertEqual(cls.type_name(), l["type_name"])
                self.assertEqual(ctypes.sizeof(cls), l["size"])
                self.assertEqual(ctypes.alignment(cls), l["align"])
                names = [f[0] for f in cls._fields_]
                self.assertEqual(names, [f["name"] for f in l["fields"]])
                for f in l["fields"]:
                    field = getattr(cls, f["name"])
                    self.assertEqual((field.offset, field.size), (f["offset"], f["size"]), f["name"])

    def test_wire_codes_name_their_values(self):
        self.assertEqual(messages.code_name("ControllerState", 1), "reached")
        self.assertEqual(messages.code_name("PlanKind", 0), "network")
        self.assertEqual(messages.code_name("NodeState", 99), "unknown")


if __name__ == "__main__":
    unittest.main()
