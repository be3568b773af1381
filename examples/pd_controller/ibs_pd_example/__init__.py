"""An example ibs-offboard controller plug-in: :class:`controller.PDController`."""
