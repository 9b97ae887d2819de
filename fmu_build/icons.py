"""Where an FMU's icon goes: FMI 2 tools show ``model.png`` from the archive root, FMI 3 tools
``terminalsAndIcons/icon.png``, described by ``terminalsAndIcons.xml`` (written here)."""


def terminals_and_icons_xml() -> str:
    """FMI 3 terminalsAndIcons.xml: the icon's place in a 200 x 200 coordinate system (no terminals)."""
    return ('<?xml version="1.0" encoding="UTF-8"?>\n<fmiTerminalsAndIcons fmiVersion="3.0">\n'
            '  <GraphicalRepresentation>\n'
            '    <CoordinateSystem x1="-100" y1="-100" x2="100" y2="100" suggestedScalingFactorTo_mm="0.1"/>\n'
            '    <Icon x1="-100" y1="-100" x2="100" y2="100"/>\n'
            '  </GraphicalRepresentation>\n</fmiTerminalsAndIcons>\n')
