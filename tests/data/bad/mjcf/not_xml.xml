this is not an XML file
